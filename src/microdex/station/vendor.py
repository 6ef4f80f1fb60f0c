"""Optional backend on SmarAct's own Python library (`smaract.ctl`, MCS2 SDK).

Imported lazily: nothing else in microdex needs the SDK. Besides the Stage API it can
stream a whole trajectory to the controller (hardware-timed), which the executor may
use instead of host-timed setpoints. Not exercised in CI (the SDK is not public on PyPI).
"""

from __future__ import annotations

import contextlib
import importlib
import importlib.util
from collections.abc import Sequence
from typing import Any

import numpy as np

from microdex.model.parts import StageLimits
from microdex.station.base import BaseStage
from microdex.station.clock import Clock
from microdex.station.errors import BackendUnavailable, StationError
from microdex.station.interfaces import Reading
from microdex.station.mcs2 import REF_START_DIR, decode_state
from microdex.station.signals import deferred

MISSING = ("the SmarAct vendor backend needs SmarAct's Python package 'smaract.ctl' "
           "(from the MCS2 SDK), which is not installed; use mcs2://HOST:PORT instead")


def vendor_available() -> bool:
    """True when `smaract.ctl` can be imported."""
    try:
        return importlib.util.find_spec("smaract.ctl") is not None
    except (ImportError, ValueError):
        return False


def load_ctl() -> Any:
    """Import `smaract.ctl` or raise BackendUnavailable with a one-line reason."""
    if not vendor_available():
        raise BackendUnavailable(MISSING)
    return importlib.import_module("smaract.ctl")


class SmarActCtlStage(BaseStage):
    """MCS2 through `smaract.ctl`; `locator` as SmarAct's FindDevices returns it."""

    def __init__(self, locator: str, *, channels: Sequence[int] = range(6),
                 limits: StageLimits | None = None, clock: Clock | None = None,
                 name: str = "smaract-ctl") -> None:
        self.ctl = load_ctl()
        super().__init__(list(channels), limits=limits, clock=clock, name=name)
        with deferred() as release:  # a signal once open waits for the try that closes
            try:
                self.handle = self.ctl.Open(locator)
            except Exception as e:
                raise StationError(f"{name}: cannot open {locator!r}: {e}") from None
            try:
                release()
                for ch in self._axes:
                    self._set_i32(ch, "MOVE_MODE", self.ctl.MoveMode.CL_ABSOLUTE)
                    self._raw_set_velocity(ch, self._vel[ch])
                    self._raw_set_acceleration(ch, self._acc[ch])
            except BaseException:  # a refused setting, or a signal: the device is closed
                self.close()
                raise

    def _call(self, fn: str, *args: Any) -> Any:
        try:
            return getattr(self.ctl, fn)(self.handle, *args)
        except Exception as e:
            raise StationError(f"{self.name}: {fn}{args!r} failed: {e}") from None

    def _set_i32(self, ch: int, prop: str, value: int) -> None:
        self._call("SetProperty_i32", ch, getattr(self.ctl.Property, prop), value)

    def _set_i64(self, ch: int, prop: str, value: int) -> None:
        self._call("SetProperty_i64", ch, getattr(self.ctl.Property, prop), value)

    def _raw_move(self, targets: dict[int, float]) -> None:
        for ch, p in targets.items():
            self._call("Move", ch, round(p * 1e12), 0)

    def _raw_read(self, axes: list[int]) -> dict[int, Reading]:
        out = {}
        for ch in axes:
            pos = self._call("GetProperty_i64", ch, self.ctl.Property.POSITION) * 1e-12
            state = self._call("GetProperty_i32", ch, self.ctl.Property.CHANNEL_STATE)
            out[ch] = Reading(pos, decode_state(int(state)))
        return out

    def _raw_stop(self, axes: list[int]) -> None:
        for ch in axes:
            self._call("Stop", ch, 0)

    def _raw_set_velocity(self, axis: int, velocity: float) -> None:
        self._set_i64(axis, "MOVE_VELOCITY", round(velocity * 1e12))

    def _raw_set_acceleration(self, axis: int, acceleration: float) -> None:
        self._set_i64(axis, "MOVE_ACCELERATION", round(acceleration * 1e12))

    def _raw_reference(self, axis: int, backward: bool) -> None:
        options = self.ctl.ReferencingOption.AUTO_ZERO | (REF_START_DIR if backward else 0)
        self._set_i32(axis, "REFERENCING_OPTIONS", options)
        self._call("Reference", axis, 0)

    def stream(self, period: float, positions: dict[int, np.ndarray]) -> None:
        """Hardware-timed trajectory: one frame of absolute positions (m) per `period`.

        Frames list channels in ascending order (`[chA, posA_pm, chB, posB_pm, ...]`); the
        sensors must be powered (no power save) and the amplifiers on while streaming.
        The stream is aborted on any error or interruption.
        """
        ctl = self.ctl
        chans = sorted(positions)
        for ch in chans:
            self._check_axis(ch)
            for p in np.asarray(positions[ch], dtype=float):
                self._check_target(ch, float(p))
            self._set_i32(ch, "SENSOR_POWER_MODE", ctl.SensorPowerMode.ENABLED)
            self._set_i32(ch, "AMPLIFIER_ENABLED", ctl.TRUE)
        self._set_i32(0, "STREAM_BASE_RATE", round(1.0 / period))
        stream = self._call("OpenStream", ctl.StreamTriggerMode.DIRECT)
        try:
            n = len(positions[chans[0]])
            for k in range(n):
                frame: list[int] = []
                for ch in chans:
                    frame += [ch, round(float(positions[ch][k]) * 1e12)]
                self._call("StreamFrame", stream, frame)
            self._call("CloseStream", stream)
        except BaseException:
            with contextlib.suppress(Exception):
                ctl.AbortStream(self.handle, stream)
            raise

    def close(self) -> None:
        """Close the device handle."""
        with contextlib.suppress(Exception):
            self.ctl.Close(self.handle)
