"""Station layer: stage/camera interfaces, simulated stage, SmarAct drivers and emulators,
and the safe executor of plans.

The simulated stage is the default backend; `station_from_url` builds a station from
"sim", "mcs://HOST:PORT", "mcs2://HOST:PORT" or "smaract-ctl://LOCATOR".

Names are imported on first use (PEP 562). The CLI starts without NumPy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from microdex._lazy import lazy_names

if TYPE_CHECKING:
    from microdex.io.runlog import RunLog, read_log
    from microdex.station.base import BaseStage, StageMove
    from microdex.station.clock import Clock, ManualClock, RealClock
    from microdex.station.controller_physics import SimController
    from microdex.station.errors import (
        BackendUnavailable,
        ConnectionLost,
        LimitViolation,
        MotionFault,
        StationError,
        TrajectoryError,
    )
    from microdex.station.executor import Executor
    from microdex.station.faults import Fault
    from microdex.station.interfaces import AxisStatus, MoveHandle, Reading, Stage, SupportsSnap
    from microdex.station.mcs import McsStage
    from microdex.station.mcs2 import Mcs2Stage
    from microdex.station.results import AxisTracking, ExecutionFault, ExecutionResult, StopRecord
    from microdex.station.simulated_stage import SimStage
    from microdex.station.station import AxisRef, Station, station_from_url
    from microdex.station.trajectory import ActuatorTrajectory, plan_arrays, to_actuator, validate
    from microdex.station.transport import SerialTransport, TcpTransport
    from microdex.station.vendor import vendor_available

_WHERE = {
    "ActuatorTrajectory": "microdex.station.trajectory",
    "AxisRef": "microdex.station.station",
    "AxisStatus": "microdex.station.interfaces",
    "AxisTracking": "microdex.station.results",
    "BackendUnavailable": "microdex.station.errors",
    "BaseStage": "microdex.station.base",
    "Clock": "microdex.station.clock",
    "ConnectionLost": "microdex.station.errors",
    "ExecutionFault": "microdex.station.results",
    "ExecutionResult": "microdex.station.results",
    "Executor": "microdex.station.executor",
    "Fault": "microdex.station.faults",
    "LimitViolation": "microdex.station.errors",
    "ManualClock": "microdex.station.clock",
    "Mcs2Stage": "microdex.station.mcs2",
    "McsStage": "microdex.station.mcs",
    "MotionFault": "microdex.station.errors",
    "MoveHandle": "microdex.station.interfaces",
    "Reading": "microdex.station.interfaces",
    "RealClock": "microdex.station.clock",
    "RunLog": "microdex.io.runlog",
    "SerialTransport": "microdex.station.transport",
    "SimController": "microdex.station.controller_physics",
    "SimStage": "microdex.station.simulated_stage",
    "Stage": "microdex.station.interfaces",
    "StageMove": "microdex.station.base",
    "Station": "microdex.station.station",
    "StationError": "microdex.station.errors",
    "StopRecord": "microdex.station.results",
    "SupportsSnap": "microdex.station.interfaces",
    "TcpTransport": "microdex.station.transport",
    "TrajectoryError": "microdex.station.errors",
    "plan_arrays": "microdex.station.trajectory",
    "read_log": "microdex.io.runlog",
    "station_from_url": "microdex.station.station",
    "to_actuator": "microdex.station.trajectory",
    "validate": "microdex.station.trajectory",
    "vendor_available": "microdex.station.vendor",
}

__all__ = [
    "ActuatorTrajectory",
    "AxisRef",
    "AxisStatus",
    "AxisTracking",
    "BackendUnavailable",
    "BaseStage",
    "Clock",
    "ConnectionLost",
    "ExecutionFault",
    "ExecutionResult",
    "Executor",
    "Fault",
    "LimitViolation",
    "ManualClock",
    "Mcs2Stage",
    "McsStage",
    "MotionFault",
    "MoveHandle",
    "Reading",
    "RealClock",
    "RunLog",
    "SerialTransport",
    "SimController",
    "SimStage",
    "Stage",
    "StageMove",
    "Station",
    "StationError",
    "StopRecord",
    "SupportsSnap",
    "TcpTransport",
    "TrajectoryError",
    "plan_arrays",
    "read_log",
    "station_from_url",
    "to_actuator",
    "validate",
    "vendor_available",
]

__getattr__, __dir__ = lazy_names(__name__, _WHERE)
