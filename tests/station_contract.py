"""Backends for the shared station contract: simulated stage, both emulators, hardware.

Hardware runs only when MICRODEX_HARDWARE=mcs://HOST:PORT, mcs+serial://DEVICE or
mcs2://HOST:PORT is set, and
its tests carry `@pytest.mark.hardware`. Everything else uses a manual clock, so the suite
is fast and exact.
"""

from __future__ import annotations

import importlib.util
import os
from collections.abc import Iterator
from dataclasses import dataclass
from urllib.parse import urlsplit

import numpy as np
import pytest

from microdex.station import (
    Clock,
    ManualClock,
    Mcs2Stage,
    McsStage,
    RealClock,
    SerialTransport,
    SimController,
    SimStage,
    Station,
    TcpTransport,
    station_from_url,
)
from microdex.station.base import BaseStage
from microdex.station.emulators import LineServer, Mcs2Emulator, McsEmulator
from microdex.station.emulators.pty_port import PtyPort

HARDWARE_ENV = "MICRODEX_HARDWARE"
PERIOD = 0.01


@dataclass
class Backend:
    """A stage under test, its clock, and (when simulated) its physics and server."""

    kind: str
    stage: BaseStage
    clock: Clock
    controller: SimController | None = None
    server: LineServer | None = None
    pty: PtyPort | None = None

    @property
    def simulated(self) -> bool:
        return self.controller is not None

    def close(self) -> None:
        self.stage.close()
        if self.pty is not None:
            self.pty.stop()
        if self.server is not None:
            self.server.stop()


def hardware_url() -> str | None:
    """The opted-in hardware URL, or None."""
    url = os.environ.get(HARDWARE_ENV, "")
    return url if urlsplit(url).scheme in ("mcs", "mcs+serial", "mcs2") else None


def make_backend(kind: str, *, seed: int = 0, referenced: bool = False,
                 n_channels: int = 6) -> Backend:
    """Build one backend: 'sim', 'mcs-emulator', 'mcs-serial-emulator' (the MCS emulator
    behind a pseudo-terminal, through pyserial), 'mcs2-emulator' or 'hardware'."""
    if kind == "hardware":
        url = hardware_url()
        assert url is not None
        clock = RealClock()
        hw = station_from_url(url, clock=clock, timeout=2.0).stages[0]
        assert isinstance(hw, BaseStage)
        return Backend(kind, hw, clock)
    clock = ManualClock()
    ctrl = SimController(n_channels, clock=clock, seed=seed, referenced=referenced)
    if kind == "sim":
        return Backend(kind, SimStage(ctrl), clock, ctrl)
    if kind == "mcs-emulator":
        server: LineServer = McsEmulator(ctrl).start()
        stage = McsStage(TcpTransport(server.host, server.port), clock=clock,
                         channels=range(n_channels), keepalive_command=True)
    elif kind == "mcs-serial-emulator":
        server = McsEmulator(ctrl)
        pty = PtyPort(server).start()
        stage = McsStage(SerialTransport(pty.path, timeout=2.0), clock=clock,
                         channels=range(n_channels), keepalive_command=True)
        return Backend(kind, stage, clock, ctrl, server, pty)
    elif kind == "mcs2-emulator":
        server = Mcs2Emulator(ctrl).start()
        stage = Mcs2Stage(TcpTransport(server.host, server.port), clock=clock,
                          channels=range(n_channels))
    else:
        raise ValueError(kind)
    return Backend(kind, stage, clock, ctrl, server)


SIMULATED: list[object] = [
    "sim", "mcs-emulator", "mcs2-emulator",
    pytest.param("mcs-serial-emulator", marks=pytest.mark.skipif(
        importlib.util.find_spec("serial") is None, reason="pyserial is not installed"))]


def backend_params() -> list[object]:
    """pytest params: the simulated backends, plus hardware when opted in (marked)."""
    hw = pytest.param("hardware", marks=[
        pytest.mark.hardware,
        pytest.mark.skipif(hardware_url() is None,
                           reason=f"set {HARDWARE_ENV}=mcs://HOST:PORT, mcs+serial://DEVICE or "
                                  f"mcs2://HOST:PORT")])
    return [*SIMULATED, hw]


def backend_fixture(request: pytest.FixtureRequest, **kw: object) -> Iterator[Backend]:
    """Body of a fixture that yields a backend and always stops it."""
    b = make_backend(request.param, **kw)  # type: ignore[arg-type]
    try:
        yield b
    finally:
        b.close()


def station_on(backend: Backend, calibration: object = None) -> Station:
    """A station using channels 0..5 of a backend's stage."""
    return Station([(backend.stage, c) for c in range(6)], calibration=calibration,
                   name=backend.kind)


def smooth_plan(duration: float = 1.0, n: int = 201, amplitude: float = 100e-6
                ) -> tuple[np.ndarray, np.ndarray]:
    """A gentle 6-axis plan (t, base) starting and ending at rest, well inside limits."""
    amplitude = min(amplitude, 0.8 * 2 * 10e-3 * duration ** 2 / np.pi ** 2)  # a <= 8 mm/s²
    t = np.linspace(0.0, duration, n)
    s = 0.5 * (1 - np.cos(np.pi * t / duration))
    base = np.zeros((n, 3, 2))
    for f in range(3):
        base[:, f, 0] = (f - 1) * 300e-6 + amplitude * s
        base[:, f, 1] = 50e-6 + 0.5 * amplitude * s * (f + 1) / 3
    return t, base


def stop_time_after(ctrl: SimController, ch: int, t_fault: float) -> float:
    """When channel `ch` stopped moving after `t_fault` (first halt, or its motion's end)."""
    halts = [t for t, why in ctrl.history(ch) if t >= t_fault - 1e-12]
    end = ctrl.motion_end_time(ch)
    return min([*halts, max(end, t_fault)])


class RecordingMcs2(Mcs2Emulator):
    """The MCS2 emulator keeping every command line it received."""

    def __init__(self, controller: SimController) -> None:
        super().__init__(controller)
        self.lines: list[str] = []

    def handle(self, line: str) -> list[str]:
        self.lines.append(line)
        return super().handle(line)


class StallingClock:
    """Simulated time whose every `every`-th wait overruns by `stall` s: a host loop that
    stalls now and then, in a repeatable way."""

    def __init__(self, every: int = 40, stall: float = 0.025) -> None:
        self._clock = ManualClock()
        self.every, self.stall, self.calls, self.stalls = every, stall, 0, 0

    def now(self) -> float:
        return self._clock.now()

    def sleep(self, dt: float) -> None:
        self._clock.sleep(dt)

    def sleep_until(self, t: float) -> None:
        self.calls += 1
        self._clock.sleep_until(t)
        if self.calls % self.every == 0:
            self.stalls += 1
            self._clock.sleep(self.stall)
