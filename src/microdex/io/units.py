"""Quantities with units at the edges: strings such as "220 µm" (or "220 um") parsed into
SI floats.

The string is parsed by our own grammar (a number, an optional exponent, then unit names
joined by `*`, `/` or spaces, each with an optional small integer power `**2` or `^2`);
pint is only asked to look up single unit names and to multiply them, so no input can make
it evaluate an expression such as `9**9**9`.

Importing pint takes about 0.35 s (it imports SciPy, Babel and Dask when they are installed),
most of a `microdex plan` process. The units scene files use (a prefixed metre, newton,
pascal or second, a degree or radian, a length per second or per second squared) are
therefore converted by a table (`_TABLE`) that gives pint's floats to the bit
(tests/test_units_table.py compares every entry); any other unit is pint's.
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


_PREFIXES = {"p": 1e-12, "n": 1e-9, "u": 1e-6, "m": 1e-3, "c": 1e-2, "": 1.0, "k": 1e3,
             "M": 1e6, "G": 1e9}
_SYMBOLS = {"m": "length", "N": "force", "Pa": "pressure", "s": "time"}
_TABLE: dict[str, tuple[str, float]] = {
    **{p + name: (dim, f) for p, f in _PREFIXES.items() for name, dim in _SYMBOLS.items()},
    **{p + "m/s": ("velocity", f) for p, f in _PREFIXES.items()},
    **{p + "m/s^2": ("acceleration", f) for p, f in _PREFIXES.items()},
    "rad": ("angle", 1.0),
    "deg": ("angle", math.pi / 180),
}
"""unit text (no spaces around `/`, `^`; `**` written `^`) -> (dimension, SI factor):
the SI value is number × factor, which is what pint computes for these"""
_OPERATOR = re.compile(r"\s*(/|\*\*|\^)\s*")
"""the operators a table unit is written with, and the spaces our grammar allows around them
(not around a lone `*`: "s* *2" is no power, and pint's grammar refuses it)"""


def _by_table(number: str, unit: str, dimension: str) -> float | None:
    """The SI value of a quantity of a `_TABLE` unit of `dimension`, else None."""
    entry = _TABLE.get(_OPERATOR.sub(r"\1", unit).replace("**", "^"))
    if entry is None or entry[0] != dimension:
        return None
    return float(number) * entry[1]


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
    example = DIMENSIONS[dimension][1]
    if isinstance(value, bool) or not isinstance(value, str):
        raise InputError(field, value, f"must be a {dimension} with its unit, e.g. '{example}'")
    if len(value) > MAX_TEXT:
        raise InputError(field, value[:20] + "...",
                         f"is longer than {MAX_TEXT} characters: not a {dimension}")
    m = _QUANTITY.fullmatch(value.replace("µ", "u").replace("μ", "u"))
    si = _by_table(m["number"], m["unit"], dimension) if m else None
    if si is None:
        si = _by_pint(field, value, m, dimension)
    if not math.isfinite(si):
        raise InputError(field, value, "must be finite")
    lo, hi = PLAUSIBLE[dimension]
    if si != 0 and not lo <= abs(si) <= hi:
        unit_si = SI_UNIT[dimension]
        raise InputError(field, value, f"must be 0 or of magnitude between {lo:g} {unit_si} "
                                       f"and {hi:g} {unit_si}")
    return si


def _by_pint(field: str, value: str, m: re.Match[str] | None, dimension: str) -> float:
    """The SI value of the quantity `m` matched in `value`, its unit looked up by pint; an
    InputError if it is none or not of `dimension`."""
    dim, example = DIMENSIONS[dimension]
    unit = _unit(m["unit"]) if m else None
    if m is None or unit is None:
        raise InputError(field, value, f"is not {_a(dimension)}: write a number and a "
                                       f"unit, e.g. '{example}'")
    q = registry().Quantity(float(m["number"]), unit)
    if dimension == "angle":
        # radian is pint's only angle base unit: "90 percent", "5 ppm" or "1 sr" root to
        # another (dimensionless ones too) and are no angle
        if registry().get_root_units(unit)[1] != registry().radian:
            raise InputError(field, value, f"is not an angle, e.g. '{example}'")
        return float(q.to("radian").magnitude)
    if not q.check(dim):
        raise InputError(field, value, f"is not a {dimension}, e.g. '{example}'")
    return float(q.to_base_units().magnitude)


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
