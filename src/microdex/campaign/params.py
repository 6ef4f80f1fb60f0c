"""The parameters a campaign can vary, their units and bounds, and how each maps onto the
simulator's `Perturbation`."""

from __future__ import annotations

import math
from dataclasses import dataclass

from microdex.errors import InputError

__all__ = ["PARAMETERS", "Parameter", "parameter"]


@dataclass(frozen=True)
class Parameter:
    """A variable parameter: its dimension (as in `parse_quantity`, or "number"), the lowest
    admissible value (`strict`: the value must exceed it), and the unit figures show."""

    name: str
    dimension: str
    minimum: float
    strict: bool
    display_scale: float
    display_unit: str
    help: str

    def check(self, field: str, value: float) -> float:
        """The value if admissible, else an InputError naming `field`."""
        if not math.isfinite(value):
            raise InputError(field, value, f"must be finite for {self.name}")
        if self.dimension == "switch" and value not in (0.0, 1.0):
            raise InputError(field, value, f"must be true or false (1 or 0) for {self.name}")
        ok = value > self.minimum if self.strict else value >= self.minimum
        if not ok:
            rel = ">" if self.strict else ">="
            raise InputError(field, value, f"must be {rel} {self.minimum:g} (SI) for {self.name}")
        return value

    def label(self) -> str:
        """Axis label, e.g. "young_modulus (GPa)"."""
        return f"{self.name} ({self.display_unit})" if self.display_unit else self.name


def _p(name: str, dim: str, minimum: float, strict: bool, scale: float, unit: str,
       text: str) -> Parameter:
    return Parameter(name, dim, minimum, strict, scale, unit, text)


PARAMETERS: dict[str, Parameter] = {p.name: p for p in (
    _p("friction", "number", 0.0, False, 1.0, "", "finger/object friction coefficient mu"),
    _p("substrate_adhesion", "pressure", 0.0, False, 1e-3, "kPa",
       "object/substrate pull-off per area f_ad^{s/o}, eq. (14)"),
    _p("substrate_friction", "number", 0.0, False, 1.0, "", "object/substrate friction mu_s"),
    _p("finger_pull_off", "force", 0.0, False, 1e6, "µN",
       "finger/object pull-off A_fo (the same drawn value for the three fingers)"),
    _p("young_modulus", "pressure", 0.0, True, 1e-9, "GPa", "fibre Young's modulus E"),
    _p("yield_strength", "pressure", 0.0, True, 1e-9, "GPa", "fibre yield strength R_e"),
    _p("radius", "length", 0.0, True, 1e6, "µm", "fibre radius R_d"),
    _p("length", "length", 0.0, True, 1e6, "µm", "fibre free length H_d"),
    _p("side", "length", 0.0, True, 1e6, "µm", "object side (resting edge length)"),
    _p("calibration_error", "length", 0.0, False, 1e6, "µm",
       "per-finger base offset: this magnitude, each finger in its own random direction"),
    _p("stage_noise", "length", 0.0, False, 1e6, "µm",
       "stage repeatability: sigma of an independent Gaussian error per axis and sample"),
    _p("stage_offset", "length", 0.0, False, 1e6, "µm",
       "stage error as a bias: per-finger, per-axis Gaussian base offset of this sigma, "
       "constant over the run"),
    _p("tilt", "angle", 0.0, False, 57.29577951308232, "deg",
       "fibre tilt from z: tip offset H_d sin(tilt), each finger in its own random direction"),
    _p("closed_loop", "switch", 0.0, False, 1.0, "",
       "1 (true): the trial runs under the closed-loop supervisor; 0 (false): open loop"),
)}


def parameter(field: str, name: str) -> Parameter:
    """The parameter called `name`; an unknown name is an InputError naming `field`."""
    try:
        return PARAMETERS[name]
    except KeyError:
        raise InputError(field, name, "is not a campaign parameter "
                         f"(known: {', '.join(PARAMETERS)})") from None
