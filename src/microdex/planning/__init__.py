"""Finger base trajectories: grasp, lift, rotation with finger gaiting, place, release."""

from microdex.planning.assemble import plan
from microdex.planning.checks import Check
from microdex.planning.grasp import rolled_contacts, two_finger_bases
from microdex.planning.plan import Phase, Plan, Samples, load_plan, plan_from_json
from microdex.planning.summary import GaitRegrasp, GaitSummary

__all__ = [
    "Check",
    "GaitRegrasp",
    "GaitSummary",
    "Phase",
    "Plan",
    "Samples",
    "load_plan",
    "plan",
    "plan_from_json",
    "rolled_contacts",
    "two_finger_bases",
]
