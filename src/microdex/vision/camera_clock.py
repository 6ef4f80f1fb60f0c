"""A camera's frame clock: frames exposed at k / rate, each delivered `latency` later."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from microdex.budgets import PLAUSIBLE, active
from microdex.errors import InputError
from microdex.model import Scene
from microdex.model.camera import CameraSettings, check_clock
from microdex.vision.camera_model import CameraModel
from microdex.vision.render import Optics

_SNAP = 1e-9
"""Frames: an instant within this share of a frame period of a delivery counts as it
(so that k / rate + latency, computed in floating point, is frame k's delivery)."""


def _instant(field: str, t: float) -> float:
    far = PLAUSIBLE["time"][1]
    if isinstance(t, bool) or not isinstance(t, int | float) or not abs(t) <= far:
        raise InputError(field, t, f"must be a time (s) within {far:g} s of 0")
    return float(t)


@dataclass(frozen=True)
class CameraClock:
    """Frame k (k = 0, 1, ...) is exposed at k / `rate` (frames/s) and delivered at
    k / rate + `latency` (s), on the clock of the run it watches."""

    rate: float
    latency: float

    def __post_init__(self) -> None:
        check_clock(self.rate, self.latency)

    @classmethod
    def of(cls, settings: CameraSettings) -> CameraClock:
        """The clock of a scene's `[camera]`."""
        return cls(settings.rate, settings.latency)

    def _frames(self, t: float) -> float:
        """Frame periods from the first delivery to `t` (fractional)."""
        return (t - self.latency) * self.rate

    def exposure_at(self, t: float) -> float:
        """Exposure instant of the newest frame delivered by time `t` (s); an InputError
        before the first delivery (t < latency)."""
        k = math.floor(self._frames(_instant("t", t)) + _SNAP)
        if k < 0:
            raise InputError("t", t, f"is before the first frame's delivery at "
                                     f"{self.latency:g} s (the camera's latency)")
        return k / self.rate

    def next_delivery(self, t: float) -> float:
        """The first delivery instant at or after `t` (s)."""
        k = max(math.ceil(self._frames(_instant("t", t)) - _SNAP), 0)
        return k / self.rate + self.latency

    def frame_times(self, t0: float, t1: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Exposure and delivery instants (s) of the frames delivered in [t0, t1]."""
        a, b = _instant("t0", t0), _instant("t1", t1)
        if b < a:
            raise InputError("t1", t1, f"must not be before t0 ({a:g} s)")
        k0 = max(math.ceil(self._frames(a) - _SNAP), 0)
        k1 = math.floor(self._frames(b) + _SNAP)
        count = max(k1 - k0 + 1, 0)
        if count > active().samples:
            raise active().refuse("samples", count, f"the frames from {a:g} s to {b:g} s")
        exposures = np.arange(k0, k0 + count, dtype=float) / self.rate
        return exposures, exposures + self.latency


def scene_camera(scene: Scene) -> tuple[CameraClock, CameraModel, Optics]:
    """The clock, camera model and optics of a scene's `[camera]` (the rest: defaults)."""
    cam = scene.camera
    return (CameraClock.of(cam), CameraModel(magnification=cam.magnification),
            Optics(noise_sigma=cam.noise, blur_sigma_px=cam.blur))
