"""Quasi-static simulator of compliant-finger micro-manipulation (paper §IV.D, DESIGN.md §1).

Driven only by commanded finger bases and the physical scene; returns a `Trace`.
See docs/simulator.md for the model, the solver and its tolerances.
"""

from microdex.sim.adapter import PlanLike, simulate, simulate_plan, task_target
from microdex.sim.outcome import ANGLE_TOL, FAILURE_KINDS, POSITION_TOL, is_failure
from microdex.sim.perturb import Perturbation
from microdex.sim.simulate import SEAT_TOL, TIME_TOL, simulate_bases
from microdex.sim.trace import Event, Outcome, Trace

EVENT_KINDS = (
    "slip_start", "slip_end", "contact_made", "contact_lost", "substrate_detach",
    "substrate_attach", "dropped", "overload", "over_bending", "support_collision",
    "corner_on_substrate", "travel_exceeded", "finger_on_substrate", "stage_limit",
    "fibre_collision", "corner_contact", "corner_lift",
)

__all__ = [
    "ANGLE_TOL",
    "EVENT_KINDS",
    "FAILURE_KINDS",
    "POSITION_TOL",
    "SEAT_TOL",
    "TIME_TOL",
    "Event",
    "Outcome",
    "Perturbation",
    "PlanLike",
    "Trace",
    "is_failure",
    "simulate",
    "simulate_bases",
    "simulate_plan",
    "task_target",
]
