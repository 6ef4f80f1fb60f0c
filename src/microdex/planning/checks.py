"""The plan's stability and safety checks: each a rule, its equation, a value and a limit."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True)
class Check:
    """One check along the plan. `upper` limits need value <= limit, else value >= limit.

    A `warning` check does not refuse the plan when it fails: the plan is made and the
    failure is reported (`plan`, `run`, the web page) before anything moves.
    """

    rule: str
    equation: str
    value: float
    limit: float
    unit: str = ""
    upper: bool = True
    warning: bool = False

    @property
    def ok(self) -> bool:
        return self.value <= self.limit if self.upper else self.value >= self.limit

    def display(self) -> tuple[float, str]:
        """Scale and unit to show the value in (µm, µN, GPa, degrees)."""
        return _display(self.unit)

    def message(self) -> str:
        rel = "exceeds" if self.upper else "is below"
        scale, unit = _display(self.unit)
        return (f"{self.value * scale:.4g}{unit} {rel} the limit {self.limit * scale:.4g}{unit}")

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["ok"] = self.ok
        return d


def _display(unit: str) -> tuple[float, str]:
    return {"m": (1e6, " µm"), "N": (1e6, " µN"), "Pa": (1e-9, " GPa"),
            "rad": (57.29577951308232, "°")}.get(unit, (1.0, f" {unit}" if unit else ""))
