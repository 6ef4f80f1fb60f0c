"""Errors that reach the user as one line (CLI exit code 2, HTTP 4xx)."""

import reprlib


class MicrodexError(Exception):
    """Base of every error microdex reports to a user as a single line."""


def shown(value: object) -> str:
    """A value's repr short enough for a one-line error: long strings, deep or long
    containers and huge integers are abbreviated, never expanded in full; a float to 12
    significant digits (-0.00022, not the unit conversion's -0.00021999999999999998)."""
    if isinstance(value, float):
        return f"{value:.12g}"
    try:
        return _SHORT.repr(value)
    except (ValueError, RecursionError):  # an integer too long to print, say
        return f"<{type(value).__name__}>"


_SHORT = reprlib.Repr()
_SHORT.maxstring = _SHORT.maxother = 80
_SHORT.maxlevel, _SHORT.maxlist, _SHORT.maxdict, _SHORT.maxlong = 3, 8, 4, 40


class InputError(MicrodexError, ValueError):
    """Bad input: names the field, the value (abbreviated) and the rule it breaks."""

    def __init__(self, field: str, value: object, rule: str) -> None:
        self.field = field
        self.value = value
        self.rule = rule
        super().__init__(f"{field} {rule}" if value is None
                         else f"{field}: {shown(value)} {rule}")


def checked_seed(seed: int | None) -> int | None:
    """A random seed as numpy takes it (None or a whole number >= 0), else an InputError."""
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise InputError("seed", seed, "must be a whole number >= 0")
    return seed


class PlanningError(MicrodexError):
    """A plan that cannot be made: names the rule, the equation and the numbers."""

    def __init__(self, rule: str, equation: str, message: str) -> None:
        self.rule = rule
        self.equation = equation
        super().__init__(f"{rule} {equation}: {message}" if equation else f"{rule}: {message}")
