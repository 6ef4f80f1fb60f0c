"""Quantities with units at the edges: strings such as "220 µm" (or "220 um") parsed into
SI floats.

The string is parsed by our own grammar (a number, an optional exponent, then unit names
joined by `*`, `/` or spaces, each with an optional small integer power `**2` or `^2`);
pint is only asked to look up single unit names and to multiply them, so no input can make
it evaluate an expression such as `9**9**9`.
"""

from __future__ import annotations

import math
import re
from functools import lru_cache
from typing import TYPE_CHECKING

from microdex.budgets import PLAUSIBLE
from microdex.errors import InputError

if TYPE_CHECKING:  # pint is imported when a unit is first looked up (it takes ~0.5 s)
    import pint

# dimension name -> (pint dimensionality, example shown in errors)
DIMENSIONS: dict[str, tuple[str, str]] = {
    "length": ("[length]", "220 µm"),
    "force": ("[force]", "450 µN"),
    "pressure": ("[pressure]", "10 kPa"),
    "angle": ("", "90 deg"),
    "velocity": ("[velocity]", "1 mm/s"),
    "acceleration": ("[acceleration]", "10 mm/s^2"),
    "time": ("[time]", "1 s"),
}


MAX_TEXT = 100
"""Longest quantity string accepted (characters)."""
MAX_POWER = 4
"""Largest |power| of one unit name (`s**2`, `m^-1`)."""
MAX_FACTORS = 4
"""Most unit names in one unit (`kg*m/s**2` has three)."""

_NUMBER = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d{1,4})?"
_QUANTITY = re.compile(rf"\s*(?P<number>{_NUMBER})\s*(?P<unit>.*?)\s*")
_FACTOR = re.compile(r"(?P<op>\s*[*/]\s*|\s+|)(?P<name>[A-Za-z_]+)"
                     r"(?:\s*(?:\*\*|\^)\s*(?P<power>[+-]?\d))?")


@lru_cache(maxsize=1)
def registry() -> pint.UnitRegistry:
    """The one unit registry (built once). Pint keeps its parsed definitions in the user's
    cache folder (0.4 s to parse, 0.1 s to read back); without a writable one it parses
    them every time."""
    import pint

    try:
        return pint.UnitRegistry(cache_folder=":auto:")
    except Exception:  # no writable folder, a cache another process is writing: parse
        return pint.UnitRegistry()


@lru_cache(maxsize=256)
def _unit(text: str) -> pint.Unit | None:
    """The pint unit of a unit text of our grammar, or None if it is not one."""
    from pint.errors import PintError

    reg = registry()
    unit = reg.dimensionless
    pos, count = 0, 0
    while pos < len(text):
        m = _FACTOR.match(text, pos)
        if m is None or m.end() == pos or (pos == 0 and m["op"]) or (pos > 0 and not m["op"]):
            return None
        count += 1
        power = int(m["power"] or 1)
        if count > MAX_FACTORS or not 0 < abs(power) <= MAX_POWER:
            return None
        try:
            named = reg.Unit(m["name"])  # one name: a registry look-up, nothing evaluated
        except (PintError, AttributeError, ValueError, TypeError):
            return None
        unit = unit / named**power if m["op"].strip() == "/" else unit * named**power
        pos = m.end()
    return unit if count else None


def parse_quantity(field: str, value: object, dimension: str) -> float:
    """Parse `value` ("3.5 µm", "90 deg", "10 mm/s^2") into an SI float, checking its
    dimension and its plausible magnitude (angles come out in radians).

    Every value must carry its unit; the error names the field, the value and the rule.
    """
    dim, example = DIMENSIONS[dimension]
    if isinstance(value, bool) or not isinstance(value, str):
        raise InputError(field, value, f"must be a {dimension} with its unit, e.g. '{example}'")
    if len(value) > MAX_TEXT:
        raise InputError(field, value[:20] + "...",
                         f"is longer than {MAX_TEXT} characters: not a {dimension}")
    m = _QUANTITY.fullmatch(value.replace("µ", "u").replace("μ", "u"))
    unit = _unit(m["unit"]) if m else None
    if m is None or unit is None:
        raise InputError(field, value, f"is not {_a(dimension)}: write a number and a "
                                       f"unit, e.g. '{example}'")
    magnitude = float(m["number"])
    q = registry().Quantity(magnitude, unit)
    if dimension == "angle":
        # radian is pint's only angle base unit: "90 percent", "5 ppm" or "1 sr" root to
        # another (dimensionless ones too) and are no angle
        if registry().get_root_units(unit)[1] != registry().radian:
            raise InputError(field, value, f"is not an angle, e.g. '{example}'")
        si = float(q.to("radian").magnitude)
    else:
        if not q.check(dim):
            raise InputError(field, value, f"is not a {dimension}, e.g. '{example}'")
        si = float(q.to_base_units().magnitude)
    if not math.isfinite(si):
        raise InputError(field, value, "must be finite")
    lo, hi = PLAUSIBLE[dimension]
    if si != 0 and not lo <= abs(si) <= hi:
        unit_si = SI_UNIT[dimension]
        raise InputError(field, value, f"must be 0 or of magnitude between {lo:g} {unit_si} "
                                       f"and {hi:g} {unit_si}")
    return si


def _a(dimension: str) -> str:
    return f"{'an' if dimension[0] in 'aeiou' else 'a'} {dimension}"


def parse_number(field: str, value: object, plausible: bool = False) -> float:
    """A dimensionless number such as a friction coefficient; `plausible`: 0 or of a
    magnitude within PLAUSIBLE["number"]."""
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InputError(field, value, "must be a number")
    try:
        number = float(value)
    except OverflowError:  # an integer beyond the floats (too long even to print)
        raise InputError(field, None, "must be finite: an integer beyond the floats") from None
    if not math.isfinite(number):
        raise InputError(field, value, "must be finite")
    lo, hi = PLAUSIBLE["number"]
    if plausible and number != 0 and not lo <= abs(number) <= hi:
        raise InputError(field, value, f"must be 0 or of magnitude between {lo:g} and {hi:g}")
    return number


SI_UNIT = {
    "length": "m",
    "force": "N",
    "pressure": "Pa",
    "angle": "rad",
    "velocity": "m/s",
    "acceleration": "m/s^2",
    "time": "s",
}


def format_si(value: float, dimension: str) -> str:
    """An SI float as a unit string that parses back to exactly the same float."""
    return f"{value!r} {SI_UNIT[dimension]}"
