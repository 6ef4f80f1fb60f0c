"""Flat-fielding: the smooth illumination under an image, estimated from the image itself.

The background field is the morphological closing of the image (a dilation then an erosion,
which fills every dark feature narrower than the kernel) done at one eighth of the scale,
then smoothed and scaled back. Dividing by it removes vignetting and gradients, so that a
global threshold (Otsu) no longer picks a dark corner as the object.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from numpy.typing import NDArray

from microdex.errors import InputError

_SCALE = 8


def background_field(image: NDArray[np.generic], feature_px: float) -> NDArray[np.float64]:
    """The background brightness under every pixel, with dark features up to `feature_px`
    (the largest dark shape's diameter, px) filled in."""
    img = np.asarray(image, dtype=np.float32)
    if img.ndim != 2 or img.size == 0:
        raise InputError("image", getattr(img, "shape", None), "must be a non-empty H×W array")
    if not (math.isfinite(feature_px) and feature_px > 0):
        raise InputError("feature size", feature_px, "must be a positive number of pixels")
    h, w = img.shape
    small = cv2.resize(img, (max(w // _SCALE, 1), max(h // _SCALE, 1)),
                       interpolation=cv2.INTER_AREA)
    k = 2 * math.ceil(feature_px / _SCALE / 2 + 1) + 1
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))
    closed = cv2.morphologyEx(small, cv2.MORPH_CLOSE, kernel, borderType=cv2.BORDER_REPLICATE)
    closed = cv2.GaussianBlur(closed, (0, 0), 1.0)
    return np.asarray(cv2.resize(closed, (w, h), interpolation=cv2.INTER_LINEAR), dtype=float)


def flat_field(image: NDArray[np.generic], feature_px: float) -> NDArray[np.uint8]:
    """`image` divided by its background field, rescaled to the field's median level."""
    img = np.asarray(image, dtype=float)
    bg = np.maximum(background_field(img, feature_px), 1.0)
    out = img / bg * float(np.median(bg))
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)
