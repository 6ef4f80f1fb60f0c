"""microdex: dexterous in-hand micro-manipulation with compliant fingers.

The public names are imported on first use (PEP 562): `import microdex` loads no NumPy,
SciPy, pint or pyarrow, and `from microdex import plan` imports the planner then.
"""

from __future__ import annotations

import sys
import types
from typing import TYPE_CHECKING, Any

from microdex._lazy import lazy_names

if TYPE_CHECKING:
    from microdex import campaign
    from microdex.design import DesignReport, design
    from microdex.errors import InputError, MicrodexError, PlanningError
    from microdex.io import load_plan, load_scene, load_trace
    from microdex.model import Body, Finger, Pose, Scene
    from microdex.planning import Plan, plan
    from microdex.sim import Perturbation, Trace, simulate

__version__ = "0.1.0"

_WHERE = {
    "Body": "microdex.model",
    "DesignReport": "microdex.design",
    "Finger": "microdex.model",
    "InputError": "microdex.errors",
    "MicrodexError": "microdex.errors",
    "Perturbation": "microdex.sim",
    "Plan": "microdex.planning",
    "PlanningError": "microdex.errors",
    "Pose": "microdex.model",
    "Scene": "microdex.model",
    "Trace": "microdex.sim",
    "campaign": "",
    "load_plan": "microdex.io",
    "load_scene": "microdex.io",
    "load_trace": "microdex.io",
    "plan": "microdex.planning",
    "simulate": "microdex.sim",
}

__all__ = [
    "Body",
    "DesignReport",
    "Finger",
    "InputError",
    "MicrodexError",
    "Perturbation",
    "Plan",
    "PlanningError",
    "Pose",
    "Scene",
    "Trace",
    "__version__",
    "campaign",
    "design",
    "load_plan",
    "load_scene",
    "load_trace",
    "plan",
    "simulate",
]

__getattr__, __dir__ = lazy_names(__name__, _WHERE)


class _Package(types.ModuleType):
    """`microdex.design` is the function `design`, as it was when imported eagerly, even
    after the submodule `microdex.design` is imported (the import system then sets the
    package's attribute to the submodule: the setter keeps the function)."""

    @property
    def design(self) -> Any:
        from microdex.design.report import design

        return design

    @design.setter
    def design(self, _submodule: Any) -> None:
        """Keep `design` the function; the submodule stays in sys.modules."""


sys.modules[__name__].__class__ = _Package
