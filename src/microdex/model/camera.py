"""The station camera of a scene (`[camera]`): its frame clock and its image defects."""

from __future__ import annotations

import math
from dataclasses import dataclass

from microdex.errors import InputError

MAX_RATE = 10_000.0
"""Fastest frame rate accepted (frames/s)."""
MAX_LATENCY = 10.0
"""Longest exposure-to-delivery latency accepted (s)."""
MAX_BLUR = 50.0
"""Widest Gaussian blur accepted (px σ): beyond it no fibre tip is left to see."""
MAX_NOISE = 255.0
"""Largest image noise accepted (grey levels RMS): the whole range of an 8-bit frame."""
PIXEL_PITCH = 4.65e-6
"""The synthetic camera's sensor pixel (m)."""
PIXEL_PITCH_RANGE = (0.5e-6, 50e-6)
"""Smallest and largest sensor pixel accepted (m): machine-vision sensors have 0.8 to 25 µm."""
OBJECT_PIXEL_RANGE = (10e-9, 100e-6)
"""Smallest and largest object-plane pixel accepted (m): 10 nm is 20 times below an optical
microscope's resolution, 100 µm the size of the smallest part."""


def _real(field: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) \
            or not math.isfinite(value):
        raise InputError(field, value, "must be a finite number")
    return float(value)


def check_clock(rate: object, latency: object) -> None:
    """A camera clock's rule: rate in (0, MAX_RATE] frames/s, latency in [0, MAX_LATENCY] s."""
    if not 0 < _real("camera.rate", rate) <= MAX_RATE:
        raise InputError("camera.rate", rate, f"must be in (0, {MAX_RATE:g}] frames/s")
    if not 0 <= _real("camera.latency", latency) <= MAX_LATENCY:
        raise InputError("camera.latency", latency, f"must be in [0, {MAX_LATENCY:g}] s")


def check_magnification(magnification: float, pixel_pitch: float = PIXEL_PITCH) -> None:
    """A camera's rules: the sensor pixel within PIXEL_PITCH_RANGE and the object-plane
    pixel, pitch / magnification, within OBJECT_PIXEL_RANGE (pitch and magnification finite
    and positive, checked before)."""
    low, high = PIXEL_PITCH_RANGE
    if not low <= pixel_pitch <= high:
        raise InputError("camera.pixel_pitch", pixel_pitch,
                         f"must be {low * 1e6:g} to {high * 1e6:g} µm")
    low, high = OBJECT_PIXEL_RANGE
    if not low <= pixel_pitch / magnification <= high:
        raise InputError("camera.magnification", magnification,
                         f"must make the object-plane pixel (pixel pitch / magnification = "
                         f"{pixel_pitch / magnification:.3g} m) {low * 1e9:g} nm to "
                         f"{high * 1e6:g} µm")


@dataclass(frozen=True)
class CameraSettings:
    """The camera that watches the scene: frames exposed every 1/`rate` s (frames/s) and
    delivered `latency` s later; each image blurred by a Gaussian of `blur` px σ, with
    `noise` grey levels RMS of additive noise, at optical `magnification` (the object-plane
    pixel is 4.65 µm / magnification: 0.93 µm at 5×).

    The defaults are the synthetic camera's (`microdex.vision.Optics`, `CameraModel`); the
    clock is built by `microdex.vision.CameraClock.of(settings)`.
    """

    rate: float = 30.0
    latency: float = 0.05
    noise: float = 2.0
    blur: float = 1.0
    magnification: float = 5.0

    def __post_init__(self) -> None:
        check_clock(self.rate, self.latency)
        if not 0 <= _real("camera.noise", self.noise) <= MAX_NOISE:
            raise InputError("camera.noise", self.noise,
                             f"must be in [0, {MAX_NOISE:g}] grey levels RMS")
        if not 0 <= _real("camera.blur", self.blur) <= MAX_BLUR:
            raise InputError("camera.blur", self.blur, f"must be in [0, {MAX_BLUR:g}] px")
        if not _real("camera.magnification", self.magnification) > 0:
            raise InputError("camera.magnification", self.magnification, "must be positive")
        check_magnification(self.magnification)
