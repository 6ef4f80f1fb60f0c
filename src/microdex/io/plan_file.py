"""Plan files (JSON, format "microdex.plan") read and checked completely on load.

Both readers use this module: the planner's `load_plan` (a full plan with its scene) and
the station's (the sample times and bases; everything else checked when present). Every
refusal is an InputError naming the field, the value and the rule.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from microdex.budgets import active
from microdex.errors import InputError
from microdex.io.scene_file import scene_from_dict
from microdex.io.text_input import check_nesting, integer_parser, read_text
from microdex.model import FINGER_COUNT, Scene

Array = NDArray[np.float64]
PLAN_FORMAT = "microdex.plan"
PLAN_VERSION = 1
VELOCITY_SLACK = 1e-6
"""Relative slack on the velocity between two samples."""
ACCELERATION_SLACK = 0.10
"""Relative slack on finite-difference accelerations (as the station allows)."""
ELEMENTS_PER_SAMPLE = 22
"""Most commas (list elements) one sample adds to a plan file: its time, 3 bases, a pose,
3 contact points and 3 forces."""
OTHER_ELEMENTS = 100_000
"""Room for the commas of the rest of a full plan (scene, phases, checks, gait)."""
FULL_PLAN_KEYS = ("scene", "task", "phases", "checks", "gait", "robust", "execution_time_s",
                  "execution_time_lower_bound_s", "manipulation_range", "manipulation_time_s")
"""The keys only a full plan holds: a document with any of them is checked as one."""


@dataclass(frozen=True)
class PlanFile:
    """The checked content of a full plan file, in SI units; the planner builds its Plan."""

    scene: Scene
    t: Array
    base: Array
    object_pose: Array
    contact_point: Array
    force: Array
    phases: tuple[tuple[str, float, float, tuple[int, ...]], ...]
    checks: tuple[tuple[str, str, float, float, str, bool, bool], ...]
    execution_time_s: float
    execution_time_lower_bound_s: float
    gait: dict[str, Any]
    robust: dict[str, Any] | None = None


def _constant(name: str) -> None:
    raise InputError("plan", name, "is not a JSON number (NaN and Infinity are refused)")


_SCENE_HEADER = re.compile(r"^[ \t]*\[object\][ \t]*(?:#.*)?$", re.MULTILINE)
"""A scene file's `[object]` table header, on a line of its own."""


def parse_plan_text(text: str, where: str = "plan") -> Any:
    """Parse JSON text of a plan: nesting and list elements within budget (counted before
    parsing: 20 million times took 28 s and 3 GB to parse), no NaN/Infinity, no huge
    integers."""
    commas = text.count(",")
    if commas > ELEMENTS_PER_SAMPLE * active().samples + OTHER_ELEMENTS:
        raise active().refuse("samples", (commas - OTHER_ELEMENTS) / ELEMENTS_PER_SAMPLE,
                              f"{where} ({commas} commas: a sample adds "
                              f"{ELEMENTS_PER_SAMPLE} at most)")
    check_nesting(text, where, "json")
    try:
        return json.loads(text, parse_int=integer_parser(where), parse_constant=_constant)
    except json.JSONDecodeError as e:
        if _SCENE_HEADER.search(text):
            raise InputError(where, None, "is a scene file (TOML), not a plan: make one with "
                                          "`microdex plan SCENE -o plan.json`") from None
        raise InputError(where, None, f"is not JSON ({e.msg}, line {e.lineno})") from None
    except RecursionError:
        raise InputError(where, None, "is nested too deeply to be a plan file") from None


def read_plan_document(path: str | Path) -> dict[str, Any]:
    """Read a plan file into its JSON mapping, checking its format and, when it has one,
    its version (not yet its content)."""
    doc = parse_plan_text(read_text(path), str(path))
    if not isinstance(doc, dict):
        raise InputError("plan", type(doc).__name__, "must be a JSON object")
    if doc.get("format") != PLAN_FORMAT:
        raise InputError("plan.format", _short(doc.get("format")),
                         f"must be '{PLAN_FORMAT}'")
    if "version" in doc:
        _check_version(doc)
    return doc


def _check_version(doc: dict[str, Any]) -> None:
    version = doc.get("version")
    if isinstance(version, bool) or version != PLAN_VERSION:
        raise InputError("plan.version", _short(version), f"must be {PLAN_VERSION}")


def is_full_plan(doc: dict[str, Any]) -> bool:
    """A full plan (with its scene) can be simulated; a bare one holds only `format`,
    `samples` and perhaps `version`. A document with any key of a full plan is one: with
    its scene deleted or its version missing it is refused, never run as a bare one."""
    return any(k in doc for k in FULL_PLAN_KEYS)


def _short(value: Any) -> Any:
    """A value small enough to be named in a one-line error."""
    text = repr(value)
    return value if len(text) <= 40 else f"{text[:37]}..."


def _array(field: str, raw: Any, shape: tuple[int, ...]) -> Array:
    """A numeric array of exactly `shape` (-1: any length) from JSON lists of finite
    numbers; booleans, strings and nulls are refused."""
    want = "x".join("N" if n < 0 else str(n) for n in shape)
    try:
        arr = np.array(raw, dtype=object)
    except ValueError:  # ragged lists
        raise InputError(field, None, f"must be an array of shape {want}") from None
    if arr.ndim != len(shape) or any(n >= 0 and n != m for n, m in zip(shape, arr.shape,
                                                                          strict=True)):
        got = list(arr.shape) if arr.ndim else _short(raw)
        raise InputError(field, got, f"must be an array of shape {want}")
    flat = arr.reshape(-1)
    if not set(map(type, flat)) <= {int, float}:
        k = next(i for i, v in enumerate(flat) if type(v) not in (int, float))
        raise InputError(f"{field}[{k}]" if arr.ndim == 1 else field, _short(flat[k]),
                         "must be a number")
    out = arr.astype(float)
    if not np.isfinite(out).all():
        raise InputError(field, None, "holds a non-finite number")
    return out


def _number(field: str, raw: Any) -> float:
    if isinstance(raw, bool) or not isinstance(raw, int | float) or not math.isfinite(raw):
        raise InputError(field, _short(raw), "must be a finite number")
    return float(raw)


def _text(field: str, raw: Any) -> str:
    if not isinstance(raw, str):
        raise InputError(field, _short(raw), "must be a string")
    return raw


def _list(field: str, raw: Any) -> list[Any]:
    if not isinstance(raw, list):
        raise InputError(field, _short(raw), "must be a list")
    return raw


def _table(field: str, raw: Any) -> dict[str, Any]:
    if not isinstance(raw, dict):
        raise InputError(field, _short(raw), "must be a JSON object")
    return raw


def check_times(t: Array) -> None:
    """Times strictly increasing, from 0 or later, ending within the duration budget."""
    dt = np.diff(t)
    if (dt <= 0).any():
        k = int(np.argmax(dt <= 0)) + 1
        raise InputError(f"samples.t[{k}]", float(t[k]), f"must be after samples.t[{k - 1}] "
                                                         f"= {float(t[k - 1])!r}: times "
                                                         "strictly increase")
    if t[0] < 0:
        raise InputError("samples.t[0]", float(t[0]), "must not be negative")
    if t[-1] > active().duration:
        raise active().refuse("duration", float(t[-1]), "the plan's last sample time (s)")


def trajectory(doc: dict[str, Any]) -> tuple[Array, Array]:
    """The checked (t (N,), base (N, 3, 2)) of a plan document."""
    samples = _table("samples", doc.get("samples"))
    raw_t = samples.get("t")
    if not isinstance(raw_t, list) or len(raw_t) < 2:
        raise InputError("samples.t", _short(raw_t), "must be a list of at least 2 times")
    if len(raw_t) > active().samples:
        raise active().refuse("samples", len(raw_t), "the plan file")
    t = _array("samples.t", raw_t, (-1,))
    check_times(t)
    base = _array("samples.base", samples.get("base"), (t.size, FINGER_COUNT, 2))
    return t, base


def check_stage_limits(scene: Scene, t: Array, base: Array) -> None:
    """Bases within the stages' travel (±travel/2 about the work frame's origin, and from
    the first sample), velocity and acceleration of the plan's scene."""
    st = scene.stages
    excursion = np.abs(base - base[0][None])
    # the work frame's origin is the stages' mid-travel (as on the station, uncalibrated)
    for name, values, limit in (("position", np.abs(base), st.travel / 2),
                                ("excursion from the first sample", excursion, st.travel / 2)):
        if (values > limit).any():
            i, f, d = (int(x) for x in np.unravel_index(int(np.argmax(values > limit)),
                                                         values.shape))
            raise InputError(f"samples.base[{i}]", f"finger {f + 1} {'xy'[d]}",
                             f"{name} {float(values[i, f, d]) * 1e3:.6g} mm is beyond the "
                             f"stages' travel limit {limit * 1e3:.6g} mm")
    dt = np.diff(t)[:, None, None]
    v = np.diff(base, axis=0) / dt
    speed = np.abs(v)
    if (speed > st.velocity * (1 + VELOCITY_SLACK)).any():
        k = int(np.argmax((speed > st.velocity * (1 + VELOCITY_SLACK)).any(axis=(1, 2))))
        raise InputError(f"samples.base[{k + 1}]", None,
                         f"moves at {float(speed[k].max()) * 1e3:.6g} mm/s at t = "
                         f"{float(t[k + 1]):.6g} s, beyond stages.velocity "
                         f"{st.velocity * 1e3:.6g} mm/s")
    if len(t) >= 3:
        a = np.abs(np.diff(v, axis=0)) / (0.5 * (dt[1:] + dt[:-1]))
        over = (a > st.acceleration * (1 + ACCELERATION_SLACK)).any(axis=(1, 2))
        if over.any():
            k = int(np.argmax(over))
            raise InputError(f"samples.base[{k + 1}]", None,
                             f"accelerates at {float(a[k].max()) * 1e3:.6g} mm/s² at t = "
                             f"{float(t[k + 1]):.6g} s, beyond stages.acceleration "
                             f"{st.acceleration * 1e3:.6g} mm/s²")


def _phases(raw: Any, t: Array) -> tuple[tuple[str, float, float, tuple[int, ...]], ...]:
    out = []
    for i, p in enumerate(_list("phases", raw)):
        fld = f"phases[{i}]"
        p = _table(fld, p)
        start, end = _number(f"{fld}.t_start", p.get("t_start")), _number(f"{fld}.t_end",
                                                                           p.get("t_end"))
        if not t[0] <= start <= end <= t[-1]:
            raise InputError(f"{fld}.t_end", end, f"must satisfy t_start <= t_end within the "
                                                  f"samples' times [{t[0]:.6g}, {t[-1]:.6g}] s")
        fingers = _list(f"{fld}.fingers", p.get("fingers"))
        if any(isinstance(f, bool) or f not in range(1, FINGER_COUNT + 1) for f in fingers):
            raise InputError(f"{fld}.fingers", _short(fingers), "must list fingers 1, 2 or 3")
        out.append((_text(f"{fld}.name", p.get("name")), start, end,
                    tuple(int(f) for f in fingers)))
    return tuple(out)


def _checks(raw: Any) -> tuple[tuple[str, str, float, float, str, bool, bool], ...]:
    out = []
    for i, c in enumerate(_list("checks", raw)):
        fld = f"checks[{i}]"
        c = _table(fld, c)
        upper, warning = c.get("upper", True), c.get("warning", False)
        for key, flag in (("upper", upper), ("warning", warning)):
            if not isinstance(flag, bool):
                raise InputError(f"{fld}.{key}", _short(flag), "must be true or false")
        out.append((_text(f"{fld}.rule", c.get("rule")),
                    _text(f"{fld}.equation", c.get("equation")),
                    _number(f"{fld}.value", c.get("value")),
                    _number(f"{fld}.limit", c.get("limit")),
                    _text(f"{fld}.unit", c.get("unit", "")), upper, warning))
    return tuple(out)


def _gait(raw: Any) -> dict[str, Any]:
    gait = _table("gait", raw)
    pickup = gait.get("pickup", [])
    if not (isinstance(pickup, list) and len(pickup) in (0, 2)
            and all(not isinstance(f, bool) and f in range(1, FINGER_COUNT + 1) for f in pickup)
            and len(set(pickup)) == len(pickup)):
        raise InputError("gait.pickup", _short(pickup), "must be two different fingers of "
                                                        "1, 2, 3")
    for i, r in enumerate(_list("gait.regrasps", gait.get("regrasps", []))):
        r = _table(f"gait.regrasps[{i}]", r)
        for key in ("new", "replaces"):
            if isinstance(r.get(key), bool) or r.get(key) not in range(1, FINGER_COUNT + 1):
                raise InputError(f"gait.regrasps[{i}].{key}", _short(r.get(key)),
                                 "must be finger 1, 2 or 3")
        if r["new"] == r["replaces"]:
            raise InputError(f"gait.regrasps[{i}].new", r["new"],
                             "must be a different finger from the one it replaces")
        if "edge" in r and not isinstance(r["edge"], str):
            raise InputError(f"gait.regrasps[{i}].edge", _short(r["edge"]), "must be text")
        if "theta_deg" in r:
            _number(f"gait.regrasps[{i}].theta_deg", r["theta_deg"])
    for i, s in enumerate(_list("gait.rotation_steps_deg", gait.get("rotation_steps_deg", []))):
        _number(f"gait.rotation_steps_deg[{i}]", s)
    if "grasp_force_N" in gait:
        _number("gait.grasp_force_N", gait["grasp_force_N"])
    if "grip_pair" in gait:
        _grip_pair(gait["grip_pair"])
    return dict(gait)


def _grip_pair(raw: Any) -> None:
    pair = _table("gait.grip_pair", raw)
    edges = pair.get("edges")
    if not (isinstance(edges, list) and len(edges) == 2
            and all(isinstance(e, int) and not isinstance(e, bool) and 0 <= e < active().vertices
                    for e in edges)):
        raise InputError("gait.grip_pair.edges", _short(edges),
                         "must be two edge indices (whole numbers >= 0)")
    for key in ("angle_deg", "misalignment_deg"):
        _number(f"gait.grip_pair.{key}", pair.get(key))


def check_plan_document(doc: dict[str, Any]) -> PlanFile:
    """Check every field of a full plan document: types, shapes, finite values, times and
    the stage limits of its own scene."""
    _check_version(doc)
    if "scene" not in doc:
        held = next(k for k in FULL_PLAN_KEYS if k in doc)
        raise InputError("scene", None, f"is required: a plan with '{held}' is a full plan "
                                        "(a bare plan holds only format, version and samples)")
    scene = scene_from_dict({**_table("scene", doc.get("scene")),
                             "task": _table("task", doc.get("task"))})
    t, base = trajectory(doc)
    samples = doc["samples"]
    n = t.size
    pose = _array("samples.object_pose", samples.get("object_pose"), (n, 3))
    force = _array("samples.force", samples.get("force"), (n, FINGER_COUNT, 2))
    contact = _contacts(samples.get("contact_point"), n)
    check_stage_limits(scene, t, base)
    return PlanFile(scene, t, base, pose, contact, force, _phases(doc.get("phases"), t),
                    _checks(doc.get("checks")),
                    _number("execution_time_s", doc.get("execution_time_s")),
                    _number("execution_time_lower_bound_s",
                            doc.get("execution_time_lower_bound_s")),
                    _gait(doc.get("gait", {})),
                    _robust(doc["robust"]) if "robust" in doc else None)


def _robust(raw: Any) -> dict[str, Any]:
    """The robust planning record (optional): a success rate in [0, 1], its 95 % interval
    around it, a whole number of trials >= 1, the spec (a table) and the chosen parameters."""
    doc = _table("robust", raw)
    rate = _number("robust.success_rate", doc.get("success_rate"))
    if not 0 <= rate <= 1:
        raise InputError("robust.success_rate", rate, "must be in [0, 1]")
    raw_iv = _list("robust.interval95", doc.get("interval95"))
    iv = [_number(f"robust.interval95[{i}]", v) for i, v in enumerate(raw_iv)]
    if len(iv) != 2 or not 0 <= iv[0] <= rate <= iv[1] <= 1:
        raise InputError("robust.interval95", _short(raw_iv),
                         "must be [low, high] with 0 <= low <= success_rate <= high <= 1")
    n = doc.get("trials")
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise InputError("robust.trials", n, "must be a whole number >= 1")
    _table("robust.spec", doc.get("spec"))
    _table("robust.parameters", doc.get("parameters"))
    return dict(doc)


def _contacts(raw: Any, n: int) -> Array:
    """Contact points (N, 3, 2): each entry [x, y] or null (a free finger: NaN)."""
    rows = _list("samples.contact_point", raw)
    if len(rows) != n or not all(isinstance(r, list) and len(r) == FINGER_COUNT for r in rows):
        raise InputError("samples.contact_point", None, f"must be {n} rows of 3 entries, "
                                                        "each [x, y] or null")
    entries = [c for r in rows for c in r]
    free = np.array([c is None for c in entries], dtype=bool)
    out = np.full((FINGER_COUNT * n, 2), np.nan)
    if not free.all():
        out[~free] = _array("samples.contact_point", [c for c in entries if c is not None],
                            (-1, 2))
    return out.reshape(n, FINGER_COUNT, 2)


def load_plan_file(path: str | Path) -> PlanFile:
    """Read and check a full plan file."""
    doc = read_plan_document(path)
    if not is_full_plan(doc):
        raise InputError(str(path), None, "is a bare plan (times and bases only): it has no "
                                          "scene to simulate")
    return check_plan_document(doc)
