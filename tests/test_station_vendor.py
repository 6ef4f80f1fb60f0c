"""The optional smaract.ctl backend, exercised against a stand-in of the SDK module."""

from __future__ import annotations

import importlib.machinery
import sys
import types
from collections.abc import Iterator
from typing import Any

import numpy as np
import pytest

from microdex.station import ManualClock, StationError, station_from_url, vendor_available
from microdex.station.mcs2 import IS_REFERENCED


def fake_ctl() -> types.ModuleType:
    """Just enough of `smaract.ctl` for the wrapper: properties, moves, streams."""
    mod = types.ModuleType("smaract.ctl")
    mod.__spec__ = importlib.machinery.ModuleSpec("smaract.ctl", None)
    names = ["MOVE_MODE", "MOVE_VELOCITY", "MOVE_ACCELERATION", "POSITION", "CHANNEL_STATE",
             "REFERENCING_OPTIONS", "STREAM_BASE_RATE", "SENSOR_POWER_MODE",
             "AMPLIFIER_ENABLED"]
    mod.Property = types.SimpleNamespace(**{n: n for n in names})  # type: ignore[attr-defined]
    mod.MoveMode = types.SimpleNamespace(CL_ABSOLUTE=0)  # type: ignore[attr-defined]
    mod.ReferencingOption = types.SimpleNamespace(AUTO_ZERO=4)  # type: ignore[attr-defined]
    mod.SensorPowerMode = types.SimpleNamespace(ENABLED=1)  # type: ignore[attr-defined]
    mod.StreamTriggerMode = types.SimpleNamespace(DIRECT=0)  # type: ignore[attr-defined]
    mod.TRUE = 1  # type: ignore[attr-defined]
    state: dict[str, Any] = {"pos": {}, "props": {}, "frames": [], "calls": []}
    mod.state = state  # type: ignore[attr-defined]

    def record(name: str) -> Any:
        def fn(*args: Any) -> Any:
            state["calls"].append((name, args))
            if name == "Open":
                return 7
            if name == "Move":
                state["pos"][args[1]] = args[2]
            elif name in ("SetProperty_i32", "SetProperty_i64"):
                state["props"][(args[1], args[2])] = args[3]
            elif name == "GetProperty_i64":
                return state["pos"].get(args[1], 0)
            elif name == "GetProperty_i32":
                return IS_REFERENCED
            elif name == "OpenStream":
                return 3
            elif name == "StreamFrame":
                state["frames"].append(args[2])
            return None
        return fn

    for name in ("Open", "Close", "Move", "Stop", "Reference", "SetProperty_i32",
                 "SetProperty_i64", "GetProperty_i32", "GetProperty_i64", "OpenStream",
                 "StreamFrame", "CloseStream", "AbortStream"):
        setattr(mod, name, record(name))
    return mod


@pytest.fixture
def ctl(monkeypatch: pytest.MonkeyPatch) -> Iterator[types.ModuleType]:
    mod = fake_ctl()
    monkeypatch.setitem(sys.modules, "smaract", types.ModuleType("smaract"))
    monkeypatch.setitem(sys.modules, "smaract.ctl", mod)
    yield mod


def test_vendor_backend_moves_reads_and_streams(ctl: types.ModuleType) -> None:
    assert vendor_available()
    station = station_from_url("smaract-ctl://network:sn:MCS2-0001", clock=ManualClock())
    stage = station.axes[0].stage
    assert stage.move_to(2, 1e-4).wait() == pytest.approx(1e-4)
    assert ("Move", (7, 2, 100_000_000, 0)) in ctl.state["calls"]
    assert ctl.state["props"][(0, "MOVE_VELOCITY")] == 1_000_000_000
    stream = stage.stream  # type: ignore[attr-defined]
    stream(0.01, {1: np.array([0.0, 1e-6]), 0: np.array([2e-6, 3e-6])})
    assert ctl.state["frames"] == [[0, 2_000_000, 1, 0], [0, 3_000_000, 1, 1_000_000]]
    assert ctl.state["props"][(0, "STREAM_BASE_RATE")] == 100
    with pytest.raises(StationError):  # checked against the soft limits first
        stream(0.01, {0: np.array([0.0, 20e-3])})
    station.close()



def test_a_failed_setup_after_open_closes_the_device(ctl: types.ModuleType) -> None:
    # the device was opened and its settings refused: the handle used to stay open
    def refuse(*args: Any) -> None:
        ctl.state["calls"].append(("SetProperty_i32", args))
        raise RuntimeError("permission denied")

    ctl.SetProperty_i32 = refuse  # type: ignore[attr-defined]
    with pytest.raises(StationError, match="permission denied"):
        station_from_url("smaract-ctl://network:sn:MCS2-0001", clock=ManualClock())
    assert ("Close", (7,)) in ctl.state["calls"]


def test_a_signal_right_after_open_closes_the_device(ctl: types.ModuleType) -> None:
    import os
    import signal

    from microdex.station.signals import StopSignal, StopSignals

    opened = ctl.Open

    def open_then_signal(*args: Any) -> Any:
        handle = opened(*args)
        os.kill(os.getpid(), signal.SIGTERM)
        return handle

    ctl.Open = open_then_signal  # type: ignore[attr-defined]
    with StopSignals(), pytest.raises(StopSignal, match="SIGTERM"):
        station_from_url("smaract-ctl://network:sn:MCS2-0001", clock=ManualClock())
    assert ("Close", (7,)) in ctl.state["calls"]


def test_a_signal_as_the_station_is_assembled_closes_the_device(
        ctl: types.ModuleType, monkeypatch: pytest.MonkeyPatch) -> None:
    # the device open and set up, then a signal before the station is returned: no one
    # else holds the handle to close it (the mcs:// links were closed there, not this one)
    import os
    import signal

    from microdex.station import station as station_module
    from microdex.station.signals import StopSignal, StopSignals

    class SignalledStation(station_module.Station):
        def __init__(self, *args: Any, **kwargs: Any) -> None:
            super().__init__(*args, **kwargs)
            os.kill(os.getpid(), signal.SIGTERM)

    monkeypatch.setattr(station_module, "Station", SignalledStation)
    with StopSignals(), pytest.raises(StopSignal, match="SIGTERM"):
        station_from_url("smaract-ctl://network:sn:MCS2-0001", clock=ManualClock())
    assert ("Close", (7,)) in ctl.state["calls"]
