"""Design, plan and simulate routes: thin over `microdex.design`, `.planning`, `.sim`."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from fastapi import APIRouter
from fastapi.responses import JSONResponse

from microdex.design import design
from microdex.mechanics import stiffness
from microdex.mechanics.supports import support_templates
from microdex.planning import Plan, plan
from microdex.reprs import FINGER_COLOURS
from microdex.sim import Trace, simulate
from microdex.web.json_body import JsonBodyRoute
from microdex.web.models import (
    CheckOut,
    DesignOut,
    EventOut,
    LimitOut,
    PhaseOut,
    PlanIn,
    PlanOut,
    PlanView,
    SceneDict,
    SceneIn,
    SimulateIn,
    SimulateOut,
)
from microdex.web.scenes import parse_scene, scene_with_task
from microdex.web.state import StateDep

router = APIRouter(prefix="/api", tags=["design, plan, simulate"], route_class=JsonBodyRoute)
VIEW_SAMPLES = 600
FORCE_SAMPLES = 1200
UM = 1e6


def pick(n: int, at_most: int, keep: tuple[int, ...] = ()) -> np.ndarray:
    """Indices of at most `at_most` evenly spread samples of n (first, last and `keep`)."""
    if n <= at_most:
        return np.arange(n)
    idx = np.unique(np.concatenate([np.linspace(0, n - 1, at_most).round().astype(int),
                                    np.asarray(keep, dtype=int)]))
    return idx[(idx >= 0) & (idx < n)]


def finite(a: np.ndarray, digits: int = 4) -> Any:
    """An array as nested lists, rounded, NaN/inf as 0 (drawing data only)."""
    return np.round(np.nan_to_num(a, nan=0.0, posinf=0.0, neginf=0.0), digits).tolist()


def jsonable(v: Any) -> Any:
    """A value of an event or result as plain JSON (non-finite floats become None)."""
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, bool | int | str) or v is None:
        return v
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple | np.ndarray):
        return [jsonable(x) for x in v]
    return str(v)


def design_job(scene: dict[str, Any]) -> dict[str, Any]:
    """Worker job: the design report of a scene mapping, as JSON."""
    report = design(parse_scene(scene))
    d = jsonable(report.to_json())
    return DesignOut(feasible=report.feasible,
                     limits=[LimitOut(**x) for x in d["limits"]],
                     violations=[LimitOut(**x) for x in d["violations"]],
                     cautions=[LimitOut(**x) for x in d["cautions"]], report=d).model_dump()


@router.post("/design", response_model=DesignOut)
def design_route(body: SceneIn, state: StateDep) -> dict[str, Any]:
    """The finger design report (2)-(8), (13)-(17); violations carry their equation."""
    out: dict[str, Any] = state.work.call("design", state.budgets.scene, design_job,
                                          body.scene)
    return out


def phases_out(phases: Any) -> list[PhaseOut]:
    """Plan phases or trace phase dicts as PhaseOut."""
    out = []
    for p in phases:
        d: dict[str, Any] = p if isinstance(p, dict) else vars(p)
        out.append(PhaseOut(name=str(d["name"]), t_start=float(d["t_start"]),
                            t_end=float(d["t_end"]), fingers=[int(f) for f in d["fingers"]]))
    return out


def plan_view(p: Plan) -> PlanView:
    """Decimated samples and geometry for the animation and Fig. 11a (µm, degrees)."""
    s, sc = p.samples, p.scene
    keep = tuple(int(np.searchsorted(s.t, ph.t_start)) for ph in p.phases)
    i = pick(len(s.t), VIEW_SAMPLES, keep)
    tip = s.base[i] - s.force[i] / stiffness(sc.finger)
    pose = np.column_stack([s.object_pose[i, 0] * UM, s.object_pose[i, 1] * UM,
                            np.degrees(s.object_pose[i, 2])])
    return PlanView(t=finite(s.t[i], 6), base_um=finite(s.base[i] * UM, 3),
                    tip_um=finite(tip * UM, 3), pose=finite(pose, 4),
                    body_um=finite(np.asarray(sc.body.vertices) * UM, 4),
                    finger_radius_um=sc.finger.radius * UM,
                    supports_um=[finite(tri * UM, 2) for tri in support_templates(sc.station)],
                    substrate_level_um=sc.substrate.level * UM,
                    finger_colours=list(FINGER_COLOURS))


def check_out(c: Any) -> CheckOut:
    scale, unit = c.display()
    return CheckOut(rule=c.rule, equation=c.equation, value=c.value, limit=c.limit,
                    unit=c.unit, upper=c.upper, ok=c.ok, warning=c.warning,
                    display_value=f"{c.value * scale:.4g}{unit}",
                    display_limit=f"{c.limit * scale:.4g}{unit}")


def plan_job(scene: SceneDict, rotation: str | None,
             translation: list[str] | None) -> tuple[Plan, dict[str, Any]]:
    """Worker job: the plan and its answer as JSON (without the id, given by the server)."""
    p = plan(scene_with_task(scene, rotation, translation))
    t0, t1 = p.manipulation_span()
    out = PlanOut(id="", phases=phases_out(p.phases),
                  checks=[check_out(c) for c in p.checks],
                  execution_time_s=p.execution_time_s,
                  execution_time_lower_bound_s=p.execution_time_lower_bound_s,
                  manipulation_time_s=t1 - t0,
                  manipulation_range=p.ranges(), gait=jsonable(p.gait.to_json()),
                  samples=len(p.samples.t), view=plan_view(p))
    return p, out.model_dump()


@router.post("/plan", response_model=PlanOut)
def plan_route(body: PlanIn, state: StateDep) -> dict[str, Any]:
    """Plan the scene's task (rotation / translation overridden when given)."""
    p, out = state.work.call("plan", state.budgets.plan, plan_job, body.scene,
                             body.rotation, body.translation)
    out["id"] = state.plans.add(p)
    return dict(out)


@router.get("/plans/{plan_id}", response_class=JSONResponse,
            responses={200: {"description": "The plan file (format microdex.plan)"}})
def plan_file(plan_id: str, state: StateDep) -> JSONResponse:
    """The full plan file of a plan made by this server, for download."""
    p: Plan = state.plans.get(plan_id)
    return JSONResponse(p.to_json(), headers={
        "content-disposition": f'attachment; filename="plan-{plan_id}.json"'})


def simulate_out(plan_id: str, trace: Trace) -> SimulateOut:
    """The trace as drawn by the page: forces (µN), events, outcome."""
    keep = tuple(int(np.searchsorted(trace.t, e.t)) for e in trace.events)
    i = pick(len(trace.t), FORCE_SAMPLES, keep + tuple(k - 1 for k in keep))
    o = trace.outcome
    return SimulateOut(
        plan_id=plan_id, success=o.success, cause=o.cause, text=trace.describe(),
        outcome=jsonable(o.to_dict()),
        events=[EventOut(t=e.t, kind=e.kind, finger=e.finger, values=jsonable(dict(e.values)))
                for e in trace.events],
        phases=phases_out(trace.phases), t=finite(trace.t[i], 6),
        force_uN=finite(trace.force[i] * UM, 3), samples=len(trace.t))


def simulate_job(plan_id: str, p: Plan) -> dict[str, Any]:
    """Worker job: simulate a plan; the answer as JSON."""
    return simulate_out(plan_id, simulate(p)).model_dump()


@router.post("/simulate", response_model=SimulateOut)
def simulate_route(body: SimulateIn, state: StateDep) -> dict[str, Any]:
    """Simulate a plan made by this server (by id) in the quasi-static simulator."""
    p = state.plans.get(body.plan_id)
    out: dict[str, Any] = state.work.call("simulate", state.budgets.simulate, simulate_job,
                                          body.plan_id, p)
    return out
