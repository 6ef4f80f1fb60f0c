"""The campaign spec: trials, seed, distributions of varied parameters and sweep grids.

Written as a `[campaign]` table (in a scene file, or in a file of its own that names its
scene), or with the compact command-line syntax `NAME=uniform:0.25:0.4`,
`NAME=0µm:20µm:5`. See docs/campaign.md.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from itertools import product
from typing import Any

import numpy as np

from microdex.budgets import PLAUSIBLE, active
from microdex.campaign.dists import (
    DIST_KINDS,
    Choice,
    Distribution,
    Fixed,
    LogNormal,
    Normal,
    Uniform,
)
from microdex.campaign.params import Parameter, parameter
from microdex.errors import InputError
from microdex.io.units import parse_number, parse_quantity

__all__ = [
    "DEFAULT_TRIALS",
    "CampaignSpec",
    "Sweep",
    "parse_sweep_option",
    "parse_vary_option",
    "spec_from_table",
]

DEFAULT_TRIALS = 100
MAX_SWEEPS = 2
SPREAD = 6.0
"""Standard deviations a normal or lognormal draw is expected within (beyond: 2e-9 of the
draws, at most one in 5,000 campaigns of the 100,000-trial budget)."""
DIST_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {  # required, optional
    "fixed": (("value",), ()),
    "uniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ("low", "high")),
    "lognormal": (("median", "sigma"), ("low", "high")),
    "choice": (("values",), ("weights",)),
}


@dataclass(frozen=True)
class Sweep:
    """A grid axis: `parameter` takes each of `values` (SI) in turn."""

    parameter: str
    values: tuple[float, ...]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (SI)."""
        return {"parameter": self.parameter, "values": list(self.values)}


@dataclass(frozen=True)
class CampaignSpec:
    """What a campaign draws: `trials` per sweep cell (the whole campaign without a sweep),
    the `seed`, the distribution of each varied parameter and up to two sweep axes;
    `closed_loop` runs every trial under the closed-loop supervisor (a sweep over the
    parameter `closed_loop = [false, true]` compares both on the same draws)."""

    trials: int = DEFAULT_TRIALS
    seed: int = 0
    vary: tuple[tuple[str, Distribution], ...] = ()
    sweep: tuple[Sweep, ...] = field(default=())
    closed_loop: bool = False

    def __post_init__(self) -> None:
        if not isinstance(self.closed_loop, bool):
            raise InputError("campaign.closed_loop", self.closed_loop, "must be true or false")
        if self.closed_loop and any(s.parameter == "closed_loop" for s in self.sweep):
            raise InputError("campaign.closed_loop", True, "cannot be set with a sweep over "
                             "closed_loop (the sweep's false cells would run closed)")
        if any(n == "closed_loop" for n, _ in self.vary):
            raise InputError("campaign.vary.closed_loop", "a distribution",
                             "must be swept ([false, true]) or set in [campaign], not drawn")
        if isinstance(self.trials, bool) or not isinstance(self.trials, int) or self.trials < 1:
            raise InputError("campaign.trials", self.trials, "must be a whole number >= 1")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InputError("campaign.seed", self.seed, "must be a whole number >= 0")
        if len(self.sweep) > MAX_SWEEPS:
            raise InputError("campaign.sweep", [s.parameter for s in self.sweep],
                             f"may hold at most {MAX_SWEEPS} parameters (a 1-D or 2-D grid)")
        total = self.trials * math.prod(len(s.values) for s in self.sweep)
        if total > active().trials:
            cells = f" x {total // self.trials} sweep cells" if self.sweep else ""
            raise active().refuse("trials", total, f"campaign.trials {self.trials}{cells}")
        names = [n for n, _ in self.vary] + [s.parameter for s in self.sweep]
        for n in names:
            parameter("campaign", n)
            if names.count(n) > 1:
                raise InputError(f"campaign.{n}", n, "is both varied and swept (or twice)")

    @property
    def cells(self) -> list[tuple[float, ...]]:
        """The sweep grid, row-major (the last axis fastest); [()] without a sweep."""
        return [tuple(c) for c in product(*(s.values for s in self.sweep))]

    @property
    def total_trials(self) -> int:
        """Number of trials of the whole campaign: cells x trials."""
        return len(self.cells) * self.trials

    @property
    def parameters(self) -> list[str]:
        """Every parameter set by the campaign: swept ones first, then varied ones."""
        return [s.parameter for s in self.sweep] + [n for n, _ in self.vary]

    def with_overrides(
        self, *, trials: int | None = None, seed: int | None = None,
        vary: Sequence[tuple[str, Distribution]] = (), sweep: Sequence[Sweep] = (),
    ) -> CampaignSpec:
        """This spec with command-line overrides: a parameter given again replaces its
        earlier distribution or sweep (and a swept one stops being varied, and back)."""
        new_v = dict(vary)
        new_s = {s.parameter: s for s in sweep}
        kept_v = [(n, d) for n, d in self.vary if n not in new_v and n not in new_s]
        kept_s = [s for s in self.sweep if s.parameter not in new_s and s.parameter not in new_v]
        return replace(
            self,
            trials=self.trials if trials is None else trials,
            seed=self.seed if seed is None else seed,
            vary=tuple(kept_v + list(new_v.items())),
            sweep=tuple(kept_s + list(new_s.values())),
        )

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready description (SI values)."""
        return {"trials": self.trials, "seed": self.seed, "closed_loop": self.closed_loop,
                "vary": {n: d.to_dict() for n, d in self.vary},
                "sweep": [s.to_dict() for s in self.sweep],
                "total_trials": self.total_trials}


# ---------------------------------------------------------------- values


def _value(fld: str, p: Parameter, raw: object, dimension: str | None = None) -> float:
    """A TOML or command-line value of parameter `p` in SI (a bare number for "number")."""
    dim = dimension or p.dimension
    if dim == "switch":
        if isinstance(raw, bool) or raw in (0, 1):
            return float(raw)
        if isinstance(raw, str) and raw.strip().lower() in ("true", "false", "0", "1"):
            return float(raw.strip().lower() in ("true", "1"))
        raise InputError(fld, raw, "must be true or false")
    if dim == "number":
        if isinstance(raw, str):
            try:
                raw = float(raw)
            except ValueError:
                raise InputError(fld, raw, "must be a number") from None
        return parse_number(fld, raw, plausible=True)
    if isinstance(raw, int | float) and not isinstance(raw, bool) and raw == 0:
        return 0.0  # a bare 0 needs no unit
    return parse_quantity(fld, raw, dim)


def _admissible(fld: str, p: Parameter, v: float) -> float:
    return p.check(fld, v)


def _make_dist(fld: str, p: Parameter, kind: str, get: Mapping[str, Any]) -> Distribution:
    """Build and check a distribution of kind `kind` from its keys (raw values)."""
    def val(key: str, dimension: str | None = None) -> float:
        return _value(f"{fld}.{key}", p, get[key], dimension)

    if kind == "fixed":
        return Fixed(_admissible(f"{fld}.value", p, val("value")))
    if kind == "uniform":
        lo, hi = val("low"), val("high")
        _admissible(f"{fld}.low", p, lo)
        if not hi >= lo:
            raise InputError(f"{fld}.high", get["high"], "must be >= low")
        return Uniform(lo, hi)
    if kind == "normal":
        mean, std = val("mean"), val("std")
        if not std >= 0:
            raise InputError(f"{fld}.std", get["std"], "must be >= 0")
        lo = val("low") if "low" in get else p.minimum
        hi = val("high") if "high" in get else math.inf
        lo = max(lo, p.minimum)
        if not hi > lo:
            raise InputError(f"{fld}.high", get.get("high"), "must be above low")
        _plausible_spread(f"{fld}.std", get["std"], p,
                          max(lo, mean - SPREAD * std), min(hi, mean + SPREAD * std))
        return Normal(mean, std, lo, hi)
    if kind == "lognormal":
        median, sigma = val("median"), val("sigma", "number")
        if not median > 0:
            raise InputError(f"{fld}.median", get["median"], "must be > 0")
        if not sigma >= 0:
            raise InputError(f"{fld}.sigma", get["sigma"], "must be >= 0 (std of the log)")
        lo = max(val("low") if "low" in get else 0.0, p.minimum)
        hi = val("high") if "high" in get else math.inf
        if not hi > lo:
            raise InputError(f"{fld}.high", get.get("high"), "must be above low")
        spread = math.exp(min(SPREAD * sigma, 700.0))  # e^700: beyond any magnitude, finite
        _plausible_spread(f"{fld}.sigma", get["sigma"], p, max(lo, median / spread),
                          min(hi, median * spread), positive=True)
        return LogNormal(median, sigma, lo, hi)
    # choice
    raw = get["values"]
    if not isinstance(raw, list | tuple) or not raw:
        raise InputError(f"{fld}.values", raw, "must be a non-empty list")
    vals = tuple(_admissible(f"{fld}.values[{i}]", p, _value(f"{fld}.values[{i}]", p, r))
                 for i, r in enumerate(raw))
    weights = None
    if "weights" in get:
        w = get["weights"]
        if not isinstance(w, list | tuple) or len(w) != len(vals):
            raise InputError(f"{fld}.weights", w, f"must be a list of {len(vals)} numbers")
        weights = tuple(parse_number(f"{fld}.weights[{i}]", x, plausible=True)
                        for i, x in enumerate(w))
        if any(x < 0 for x in weights) or sum(weights) <= 0:
            raise InputError(f"{fld}.weights", w, "must be >= 0 with a positive sum")
    return Choice(vals, weights)


def _plausible_spread(fld: str, raw: object, p: Parameter, low: float, high: float,
                      positive: bool = False) -> None:
    """Refuse a spread whose draws within `SPREAD` standard deviations, [low, high], leave
    the plausible magnitudes of the parameter's dimension (`positive`: never 0, so too
    small a magnitude is refused too): its trials would simulate impossible physics."""
    least, greatest = PLAUSIBLE.get(p.dimension, PLAUSIBLE["number"])
    if max(abs(low), abs(high)) > greatest or (positive and 0 < low < least):
        raise InputError(fld, raw, f"draws values from {low:.3g} to {high:.3g} within six "
                         "standard deviations, beyond the plausible magnitudes "
                         f"{least:g} to {greatest:g} (SI) of a {p.dimension}: narrow it, or "
                         "bound it with low and high")


def _dist_from_toml(fld: str, p: Parameter, raw: object) -> Distribution:
    if not isinstance(raw, dict):  # a bare value: fixed
        return Fixed(_admissible(fld, p, _value(fld, p, raw)))
    kind = raw.get("dist")
    if kind not in DIST_KINDS:
        raise InputError(f"{fld}.dist", kind, f"must be one of {', '.join(DIST_KINDS)}")
    need, opt = DIST_KEYS[kind]
    for k in raw:
        if k != "dist" and k not in need and k not in opt:
            raise InputError(f"{fld}.{k}", raw[k], f"is not a key of a {kind} distribution "
                             f"(keys: {', '.join(need + opt)})")
    for k in need:
        if k not in raw:
            raise InputError(f"{fld}.{k}", None, f"is required for a {kind} distribution")
    return _make_dist(fld, p, kind, raw)


def _grid(fld: str, p: Parameter, lo: float, hi: float, steps: object) -> tuple[float, ...]:
    if isinstance(steps, str):
        try:
            steps = int(steps)
        except ValueError:
            raise InputError(f"{fld}.steps", steps, "must be a whole number >= 1") from None
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        raise InputError(f"{fld}.steps", steps, "must be a whole number >= 1")
    if steps == 1 and lo != hi:
        raise InputError(f"{fld}.steps", steps, "must be >= 2 when from != to")
    if steps > active().trials:  # each step is a cell of at least one trial
        raise active().refuse("trials", steps, f"{fld} in {steps} steps")
    vals = tuple(float(v) for v in np.linspace(lo, hi, steps))
    for v in vals:
        _admissible(fld, p, v)
    return vals


def _sweep_from_toml(fld: str, name: str, p: Parameter, raw: object) -> Sweep:
    if isinstance(raw, list):
        if not raw:
            raise InputError(fld, raw, "must list at least one value")
        return Sweep(name, tuple(_admissible(f"{fld}[{i}]", p, _value(f"{fld}[{i}]", p, r))
                                 for i, r in enumerate(raw)))
    if not isinstance(raw, dict):
        raise InputError(fld, raw, "must be { from = ..., to = ..., steps = N } or a list")
    for k in raw:
        if k not in ("from", "to", "steps"):
            raise InputError(f"{fld}.{k}", raw[k], "is not a sweep key (from, to, steps)")
    for k in ("from", "to", "steps"):
        if k not in raw:
            raise InputError(f"{fld}.{k}", None, "is required in a sweep")
    lo = _value(f"{fld}.from", p, raw["from"])
    hi = _value(f"{fld}.to", p, raw["to"])
    return Sweep(name, _grid(fld, p, lo, hi, raw["steps"]))


def spec_from_table(table: Mapping[str, Any], prefix: str = "campaign") -> CampaignSpec:
    """Parse a `[campaign]` table (already read from TOML) into a CampaignSpec.

    Keys: `trials`, `seed`, `[campaign.vary]` (name = value or { dist = ..., ... }),
    `[campaign.sweep]` (name = { from, to, steps } or a list). `scene` is allowed (and
    ignored here: `load_campaign` reads it).
    """
    for k in table:
        if k not in ("trials", "seed", "vary", "sweep", "scene", "closed_loop"):
            raise InputError(f"{prefix}.{k}", table[k], "is not a campaign key (trials, seed, "
                             "vary, sweep, scene, closed_loop)")
    trials = table.get("trials", DEFAULT_TRIALS)
    seed = table.get("seed", 0)
    vary: list[tuple[str, Distribution]] = []
    sweep: list[Sweep] = []
    for key in ("vary", "sweep"):
        sub = table.get(key, {})
        if not isinstance(sub, dict):
            raise InputError(f"{prefix}.{key}", sub, "must be a table")
        for name, raw in sub.items():
            fld = f"{prefix}.{key}.{name}"
            p = parameter(fld, name)
            if key == "vary":
                vary.append((name, _dist_from_toml(fld, p, raw)))
            else:
                sweep.append(_sweep_from_toml(fld, name, p, raw))
    for k, v in (("trials", trials), ("seed", seed)):
        if isinstance(v, bool) or not isinstance(v, int):
            raise InputError(f"{prefix}.{k}", v, "must be a whole number")
    closed = table.get("closed_loop", False)
    if not isinstance(closed, bool):
        raise InputError(f"{prefix}.closed_loop", closed, "must be true or false")
    return CampaignSpec(trials=trials, seed=seed, vary=tuple(vary), sweep=tuple(sweep),
                        closed_loop=closed)


# ---------------------------------------------------------------- command line


def _split(option: str, text: str) -> tuple[str, Parameter, str]:
    name, sep, rest = text.partition("=")
    name = name.strip()
    if not sep or not name or not rest.strip():
        raise InputError(option, text, "must be NAME=VALUE, e.g. friction=uniform:0.25:0.4")
    return name, parameter(f"{option} {name}", name), rest.strip()


def parse_vary_option(text: str) -> tuple[str, Distribution]:
    """`NAME=DIST` of `--vary`: `fixed:V` (or just `V`), `uniform:LOW:HIGH`,
    `normal:MEAN:STD[:LOW:HIGH]`, `lognormal:MEDIAN:SIGMA[:LOW:HIGH]`, `choice:V1:V2:...`;
    values with units without spaces, e.g. `young_modulus=uniform:200GPa:600GPa`."""
    name, p, rest = _split("--vary", text)
    fld = f"--vary {name}"
    parts = [s.strip() for s in rest.split(":")]
    kind = parts[0]
    if kind not in DIST_KINDS:
        if len(parts) == 1:
            return name, Fixed(_admissible(fld, p, _value(fld, p, kind)))
        raise InputError(f"{fld}", kind, f"distribution must be one of {', '.join(DIST_KINDS)}")
    args = parts[1:]
    if kind == "choice":
        if not args:
            raise InputError(fld, rest, "must be choice:V1:V2:...")
        return name, _make_dist(fld, p, kind, {"values": args})
    need, opt = DIST_KEYS[kind]
    keys = need + opt
    if not len(need) <= len(args) <= len(keys):
        raise InputError(fld, rest, f"must be {kind}:" + ":".join(k.upper() for k in need)
                         + "".join(f"[:{k.upper()}]" for k in opt))
    return name, _make_dist(fld, p, kind, dict(zip(keys, args, strict=False)))


def parse_sweep_option(text: str) -> Sweep:
    """`NAME=FROM:TO:STEPS` of `--sweep` (e.g. `calibration_error=0µm:20µm:5`), or
    `NAME=V1,V2,...` for explicit values."""
    name, p, rest = _split("--sweep", text)
    fld = f"--sweep {name}"
    if "," in rest or ":" not in rest:
        vals = [s.strip() for s in rest.split(",")]
        return Sweep(name, tuple(_admissible(fld, p, _value(fld, p, v)) for v in vals))
    parts = [s.strip() for s in rest.split(":")]
    if len(parts) != 3:
        raise InputError(fld, rest, "must be FROM:TO:STEPS, e.g. 0µm:20µm:5")
    lo, hi = _value(f"{fld} from", p, parts[0]), _value(f"{fld} to", p, parts[1])
    return Sweep(name, _grid(fld, p, lo, hi, parts[2]))


def parse_options(
    vary: Iterable[str], sweep: Iterable[str]
) -> tuple[list[tuple[str, Distribution]], list[Sweep]]:
    """All `--vary` and `--sweep` options; a parameter given twice is refused (the last
    one replaced the first without a word)."""
    v = [parse_vary_option(x) for x in vary]
    s = [parse_sweep_option(x) for x in sweep]
    varied, swept = [n for n, _ in v], [x.parameter for x in s]
    for name in dict.fromkeys(varied + swept):
        n_v, n_s = varied.count(name), swept.count(name)
        if n_v + n_s > 1:
            option = "--vary" if n_s == 0 else "--sweep" if n_v == 0 else "--vary and --sweep"
            raise InputError(option, name, "is given twice: each parameter takes one "
                                           "distribution or one sweep")
    return v, s
