"""Robustness campaigns: Monte Carlo draws and sweeps of physical parameters around the
nominal scene (paper §IV.D), simulated on local cores or on a Dask cluster.

See docs/campaign.md.

Names are imported on first use (PEP 562): `microdex campaign --help` loads no SciPy,
pint or pyarrow.
"""

from __future__ import annotations

import sys
import types
from typing import TYPE_CHECKING, Any

from microdex._lazy import lazy_names

if TYPE_CHECKING:
    from microdex.campaign.design import Trial, perturbation, trial
    from microdex.campaign.dists import Choice, Distribution, Fixed, LogNormal, Normal, Uniform
    from microdex.campaign.folder import CampaignFolder
    from microdex.campaign.params import PARAMETERS, Parameter
    from microdex.campaign.results import CampaignResult, rows_to_table, tables_equal
    from microdex.campaign.run import run_campaign
    from microdex.campaign.source import CampaignSource, load_campaign
    from microdex.campaign.spec import (
        CampaignSpec,
        Sweep,
        parse_sweep_option,
        parse_vary_option,
        spec_from_table,
    )
    from microdex.campaign.stats import ranked_causes, wilson

_WHERE = {
    "CampaignFolder": "microdex.campaign.folder",
    "CampaignResult": "microdex.campaign.results",
    "CampaignSource": "microdex.campaign.source",
    "CampaignSpec": "microdex.campaign.spec",
    "Choice": "microdex.campaign.dists",
    "Distribution": "microdex.campaign.dists",
    "Fixed": "microdex.campaign.dists",
    "LogNormal": "microdex.campaign.dists",
    "Normal": "microdex.campaign.dists",
    "PARAMETERS": "microdex.campaign.params",
    "Parameter": "microdex.campaign.params",
    "Sweep": "microdex.campaign.spec",
    "Trial": "microdex.campaign.design",
    "Uniform": "microdex.campaign.dists",
    "load_campaign": "microdex.campaign.source",
    "parse_sweep_option": "microdex.campaign.spec",
    "parse_vary_option": "microdex.campaign.spec",
    "perturbation": "microdex.campaign.design",
    "ranked_causes": "microdex.campaign.stats",
    "rows_to_table": "microdex.campaign.results",
    "run_campaign": "microdex.campaign.run",
    "spec_from_table": "microdex.campaign.spec",
    "tables_equal": "microdex.campaign.results",
    "trial": "microdex.campaign.design",
    "wilson": "microdex.campaign.stats",
}

__all__ = [
    "PARAMETERS",
    "CampaignFolder",
    "CampaignResult",
    "CampaignSource",
    "CampaignSpec",
    "Choice",
    "Distribution",
    "Fixed",
    "LogNormal",
    "Normal",
    "Parameter",
    "Sweep",
    "Trial",
    "Uniform",
    "load_campaign",
    "parse_sweep_option",
    "parse_vary_option",
    "perturbation",
    "ranked_causes",
    "rows_to_table",
    "run_campaign",
    "spec_from_table",
    "tables_equal",
    "trial",
    "wilson",
]

__getattr__, __dir__ = lazy_names(__name__, _WHERE)


class _CallableModule(types.ModuleType):
    """Makes `microdex.campaign(...)` the same call as `microdex.campaign.run_campaign(...)`."""

    def __call__(self, *args: Any, **kwargs: Any) -> CampaignResult:
        from microdex.campaign.run import run_campaign

        return run_campaign(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
