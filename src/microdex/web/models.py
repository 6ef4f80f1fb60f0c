"""Request and response bodies of the JSON API (pydantic; requests forbid unknown fields)."""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

SceneDict = dict[str, dict[str, Any]]
"""A scene-file mapping: sections of keys with unit strings, as in the TOML files."""


class Request(BaseModel):
    """Base of every request body: unknown fields are refused, and so is half a surrogate
    pair ("\\ud800", valid JSON) in any key or string, which no UTF-8 answer can hold."""

    model_config = ConfigDict(extra="forbid")

    @model_validator(mode="before")
    @classmethod
    def _utf8_only(cls, data: Any) -> Any:
        where = lone_surrogate(data)
        if where is not None:
            raise PydanticCustomError("lone_surrogate", "holds a lone surrogate: not UTF-8 text",
                                      {"path": where})
        return data


def _encodes(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def lone_surrogate(data: Any) -> str | None:
    """The path (`.key[i]`) of the first key or string of a JSON value that is no UTF-8
    text, or None (iterative: the JSON parser bounds the depth, not this)."""
    todo: list[tuple[str, Any]] = [("", data)]
    while todo:
        path, v = todo.pop()
        if isinstance(v, str) and not _encodes(v):
            return path
        if isinstance(v, dict):
            for k, x in v.items():
                name = k if isinstance(k, str) and _encodes(k) else None
                if name is None:
                    return path
                todo.append((f"{path}.{name}", x))
        elif isinstance(v, list):
            todo += [(f"{path}[{i}]", x) for i, x in enumerate(v)]
    return None


class ErrorOut(BaseModel):
    """Every 4xx body: the one-line message (the CLI's, for library errors)."""

    error: str


class Health(BaseModel):
    version: str
    token_required: bool
    campaign_available: bool
    station_available: bool
    jobs_running: int = Field(description="heavy jobs now running in the worker processes")


class ExampleInfo(BaseModel):
    name: str
    title: str


class SceneIn(Request):
    scene: SceneDict = Field(description="Scene-file mapping, units as strings.")


class SceneOut(BaseModel):
    name: str
    scene: SceneDict
    summary: dict[str, Any]
    campaign: dict[str, Any] | None = None
    campaign_toml: str | None = Field(None, description="the same [campaign] table as TOML")


class LimitOut(BaseModel):
    rule: str
    equation: str
    value: float
    limit: float
    unit: str
    message: str
    ok: bool


class DesignOut(BaseModel):
    feasible: bool
    limits: list[LimitOut]
    violations: list[LimitOut]
    cautions: list[LimitOut]
    report: dict[str, Any]


class PlanIn(Request):
    scene: SceneDict
    rotation: str | None = Field(None, max_length=64, description='e.g. "180 deg"')
    translation: list[str] | None = Field(None, min_length=2, max_length=2,
                                          description='e.g. ["100 µm", "0 µm"]')


class PhaseOut(BaseModel):
    name: str
    t_start: float
    t_end: float
    fingers: list[int]


class CheckOut(BaseModel):
    rule: str
    equation: str
    value: float
    limit: float
    unit: str
    upper: bool
    ok: bool
    warning: bool  # a failed warning check leaves the plan made, and is shown as a warning
    display_value: str
    display_limit: str


class PlanView(BaseModel):
    """Samples for drawing (µm, degrees): bases, fibre tips, object pose, geometry."""

    t: list[float]
    base_um: list[list[list[float]]]
    tip_um: list[list[list[float]]]
    pose: list[list[float]] = Field(description="x_um, y_um, theta_deg per sample")
    body_um: list[list[float]]
    finger_radius_um: float
    supports_um: list[list[list[float]]]
    substrate_level_um: float
    finger_colours: list[str] = Field(description="fingers 1, 2, 3 as in the report's figures")


class PlanOut(BaseModel):
    id: str
    phases: list[PhaseOut]
    checks: list[CheckOut]
    execution_time_s: float
    execution_time_lower_bound_s: float
    manipulation_time_s: float
    manipulation_range: dict[str, dict[str, float]]
    gait: dict[str, Any]
    samples: int
    view: PlanView


class SimulateIn(Request):
    plan_id: str = Field(max_length=64)


class EventOut(BaseModel):
    t: float
    kind: str
    finger: int | None
    values: dict[str, Any]


class SimulateOut(BaseModel):
    plan_id: str
    success: bool
    cause: str | None
    text: str
    outcome: dict[str, Any]
    events: list[EventOut]
    phases: list[PhaseOut]
    t: list[float]
    force_uN: list[list[list[float]]] = Field(description="(N, 3, 2): finger, x/y")
    samples: int


class JobOut(BaseModel):
    id: str
    kind: str
    status: str
    message: str | None = None
    progress: dict[str, Any] = Field(default_factory=dict)
    result: dict[str, Any] | None = None
