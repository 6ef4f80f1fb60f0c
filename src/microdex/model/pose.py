"""Planar pose of a rigid body in the work frame."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class Pose:
    """Object pose in the work frame W: centre (x, y) in metres, angle theta in radians (CCW)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0

    def matrix(self) -> NDArray[np.float64]:
        """Homogeneous transform T from the object frame to the work frame, eq. (11)."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return np.array([[c, -s, self.x], [s, c, self.y], [0.0, 0.0, 1.0]])

    def to_world(self, points: ArrayLike) -> NDArray[np.float64]:
        """Map points (..., 2) from the object frame to the work frame, eq. (11)."""
        p = np.asarray(points, dtype=float)
        c, s = math.cos(self.theta), math.sin(self.theta)
        out = np.empty_like(p)
        out[..., 0] = c * p[..., 0] - s * p[..., 1] + self.x
        out[..., 1] = s * p[..., 0] + c * p[..., 1] + self.y
        return out

    def to_object(self, points: ArrayLike) -> NDArray[np.float64]:
        """Map points (..., 2) from the work frame to the object frame (inverse of eq. (11))."""
        p = np.asarray(points, dtype=float)
        c, s = math.cos(self.theta), math.sin(self.theta)
        dx, dy = p[..., 0] - self.x, p[..., 1] - self.y
        out = np.empty_like(p)
        out[..., 0] = c * dx + s * dy
        out[..., 1] = -s * dx + c * dy
        return out

    def as_array(self) -> NDArray[np.float64]:
        """The pose as [x, y, theta]."""
        return np.array([self.x, self.y, self.theta])
