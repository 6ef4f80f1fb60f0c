"""Finger base trajectories: grasp, lift, rotation with finger gaiting, place, release.

Plan files are read and written by `microdex.io` (`load_plan`, `save_plan`)."""

from microdex.planning.assemble import plan
from microdex.planning.checks import Check
from microdex.planning.grasp import rolled_contacts, two_finger_bases
from microdex.planning.held import HeldState, gripped_at_rotation_force, plan_from_held
from microdex.planning.plan import Phase, Plan, Samples
from microdex.planning.summary import GaitRegrasp, GaitSummary

__all__ = [
    "Check",
    "GaitRegrasp",
    "GaitSummary",
    "HeldState",
    "Phase",
    "Plan",
    "Samples",
    "gripped_at_rotation_force",
    "plan",
    "plan_from_held",
    "rolled_contacts",
    "two_finger_bases",
]
