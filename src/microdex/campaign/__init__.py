"""Robustness campaigns: Monte Carlo draws and sweeps of physical parameters around the
nominal scene (paper §IV.D), simulated on local cores or on a Dask cluster.

See docs/campaign.md.
"""

import sys
import types
from typing import Any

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


class _CallableModule(types.ModuleType):
    """Makes `microdex.campaign(...)` the same call as `microdex.campaign.run_campaign(...)`."""

    def __call__(self, *args: Any, **kwargs: Any) -> CampaignResult:
        return run_campaign(*args, **kwargs)


sys.modules[__name__].__class__ = _CallableModule
