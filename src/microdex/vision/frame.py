"""Frames and the minimal camera interface every backend implements."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from microdex.errors import InputError


@dataclass(frozen=True, eq=False)
class Frame:
    """One grey-level image (H×W, uint8) and the time it was taken (s: the `time.time()`
    clock, or a digital twin's plan clock for its frames, exposure instants)."""

    image: NDArray[np.uint8]
    timestamp: float

    def __post_init__(self) -> None:
        if self.image.ndim != 2 or self.image.dtype != np.uint8:
            raise InputError(
                "frame.image", f"{self.image.dtype} {self.image.shape}", "must be H×W uint8"
            )


@runtime_checkable
class Camera(Protocol):
    """Anything that can take a picture: synthetic, OpenCV device, replay folder."""

    def snap(self) -> Frame:
        """Take one frame."""
        ...


def to_grey_uint8(image: NDArray[np.generic]) -> NDArray[np.uint8]:
    """Convert a BGR/BGRA/grey image of any integer or float type to H×W uint8."""
    import cv2

    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2GRAY)
    elif img.ndim == 3 and img.shape[2] == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    elif img.ndim == 3 and img.shape[2] == 1:
        img = img[:, :, 0]
    if img.ndim != 2:
        raise InputError("frame.image", img.shape, "must be a grey or colour image")
    if img.dtype == np.uint8:
        return np.ascontiguousarray(img)
    if img.dtype == np.uint16:
        return (img >> 8).astype(np.uint8)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
