"""Closed-loop manipulation (issue 13): the camera and the fibres as force sensors correct
what calibration, tilt and the unknown adhesion get wrong.

`Supervisor(plan, plant).run()` plays a plan on a `Plant` (the simulated station
`SimPlant`, or a real one) and returns what it commanded and logged; `supervised_trace`
judges the run on the simulator.
"""

from microdex.closedloop.plant import Plant, SimPlant
from microdex.closedloop.recover import RecoveryPolicy
from microdex.closedloop.supervisor import GaveUp, Policy, SupervisedRun, Supervisor

__all__ = ["GaveUp", "Plant", "Policy", "RecoveryPolicy", "SimPlant", "SupervisedRun",
           "Supervisor"]
