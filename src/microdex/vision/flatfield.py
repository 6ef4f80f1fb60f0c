"""Flat-fielding: the smooth illumination under an image, estimated from the image itself.

The background is modelled as a cubic surface in (u, v) (a gradient and a radial
vignetting are quadratic) fitted at one eighth of the scale to the pixels it explains:
dark shapes (the object, the substrate, tip holders) lie below it and are dropped,
iteratively, as one-sided outliers. Dividing by it removes vignetting and gradients, so that
a global threshold (Otsu) no longer picks a dark corner as the object.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from microdex.errors import InputError

_SCALE = 8
_PASSES = 6
_BELOW = 2.5  # robust σ below the surface beyond which a pixel is not background


def _basis(u: NDArray[np.float64], v: NDArray[np.float64]) -> NDArray[np.float64]:
    """The 10 monomials of degree ≤ 3 in (u, v)."""
    return np.stack([u**i * v**j for i in range(4) for j in range(4 - i)], axis=-1)


def _least_squares(a: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
    """min |a c − y| by the normal equations: 10 unknowns on [0, 1]-scaled monomials are well
    conditioned, and the sums (einsum, no BLAS threads) stay fast on a loaded machine, where
    a threaded LAPACK solve of this size took 150 ms."""
    return np.asarray(np.linalg.solve(np.einsum("ni,nj->ij", a, a), np.einsum("ni,n->i", a, y)))


def background_field(image: NDArray[np.generic]) -> NDArray[np.float64]:
    """The background brightness under every pixel (a robust cubic surface)."""
    img = np.asarray(image, dtype=np.float32)
    if img.ndim != 2 or img.size == 0:
        raise InputError("image", getattr(img, "shape", None), "must be a non-empty H×W array")
    h, w = img.shape
    small = cv2.resize(img, (max(w // _SCALE, 2), max(h // _SCALE, 2)),
                       interpolation=cv2.INTER_AREA).astype(float)
    sv, su = np.mgrid[0:small.shape[0], 0:small.shape[1]]
    scale = max(small.shape)
    a = _basis(su.ravel() / scale, sv.ravel() / scale)
    y = small.ravel()
    keep = y >= np.median(y)  # start from the brighter half
    coef = np.zeros(a.shape[1])
    for _ in range(_PASSES):
        coef = _least_squares(a[keep], y[keep])
        res = y - a @ coef
        sigma = 1.4826 * float(np.median(np.abs(res[keep]))) + 1e-6
        new = res > -_BELOW * sigma
        if np.array_equal(new, keep) or new.sum() < a.shape[1] * 4:
            break
        keep = new
    surface = (a @ coef).reshape(small.shape).astype(np.float32)
    # the smooth surface, interpolated back (pixel centres align as in INTER_AREA)
    return np.asarray(cv2.resize(surface, (w, h), interpolation=cv2.INTER_LINEAR), dtype=float)


def flat_field(image: NDArray[np.generic]) -> NDArray[np.uint8]:
    """`image` divided by its background field, rescaled to the field's median level."""
    img = np.asarray(image, dtype=float)
    bg = np.maximum(background_field(img), 1.0)
    out = img / bg * float(np.median(bg))
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)
