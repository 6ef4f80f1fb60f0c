"""Finger base trajectories: grasp, lift, rotation with finger gaiting, place, release.

Plan files are read and written by `microdex.io` (`load_plan`, `save_plan`)."""

from microdex.planning.assemble import plan
from microdex.planning.checks import Check
from microdex.planning.grasp import rolled_contacts, two_finger_bases
from microdex.planning.plan import Phase, Plan, Samples
from microdex.planning.summary import GaitRegrasp, GaitSummary

__all__ = [
    "Check",
    "GaitRegrasp",
    "GaitSummary",
    "Phase",
    "Plan",
    "Samples",
    "plan",
    "rolled_contacts",
    "two_finger_bases",
]
