"""The manipulated object: a rigid convex polygon of given thickness."""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from microdex.errors import InputError
from microdex.model.pose import Pose


def _snap(value: float, tiny: float) -> float:
    return 0.0 if abs(value) < tiny else value


@dataclass(frozen=True)
class Body:
    """A convex polygon in its object frame R_o (origin at its centroid), vertices CCW, metres.

    `thickness` is the object depth h along z; `material` is informative.
    """

    vertices: tuple[tuple[float, float], ...]
    thickness: float
    material: str = ""
    shape: str = "polygon"

    def __post_init__(self) -> None:
        if len(self.vertices) < 3:
            raise InputError("object.vertices", len(self.vertices), "must have at least 3 vertices")
        if not self.thickness > 0:
            raise InputError("object.thickness", self.thickness, "must be positive")
        v = np.asarray(self.vertices, dtype=float)
        if not np.all(np.isfinite(v)):
            raise InputError("object.vertices", self.vertices, "must be finite numbers")
        d = np.roll(v, -1, axis=0) - v
        cross = d[:, 0] * np.roll(d[:, 1], -1) - d[:, 1] * np.roll(d[:, 0], -1)
        if np.any(cross <= 0):
            raise InputError("object.vertices", "polygon", "must be convex and counter-clockwise")

    @classmethod
    def square(cls, side: float, thickness: float, material: str = "") -> Body:
        """A square of edge `side` with its edges along the object axes."""
        if not side > 0:
            raise InputError("object.side", side, "must be positive")
        return cls.rectangle(side, side, thickness, material, shape="square")

    @classmethod
    def rectangle(
        cls, width: float, height: float, thickness: float, material: str = "",
        shape: str = "rectangle",
    ) -> Body:
        """A rectangle `width` along x by `height` along y, centred on the origin."""
        if not width > 0:
            raise InputError("object.width", width, "must be positive")
        if not height > 0:
            raise InputError("object.height", height, "must be positive")
        a, b = width / 2, height / 2
        verts = ((-a, -b), (a, -b), (a, b), (-a, b))
        return cls(verts, thickness, material, shape)

    @classmethod
    def polygon(
        cls, vertices: list[tuple[float, float]], thickness: float, material: str = ""
    ) -> Body:
        """A convex polygon; vertices are re-centred on their area centroid and made CCW."""
        v = np.asarray(vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or len(v) < 3:
            raise InputError("object.vertices", vertices, "must be a list of at least 3 [x, y]")
        x, y = v[:, 0], v[:, 1]
        cross = x * np.roll(y, -1) - np.roll(x, -1) * y
        area = cross.sum() / 2
        if area == 0:
            raise InputError("object.vertices", vertices, "must enclose a non-zero area")
        if area < 0:
            v, cross, area = v[::-1], -cross[::-1], -area
            x, y = v[:, 0], v[:, 1]
            cross = x * np.roll(y, -1) - np.roll(x, -1) * y
        cx = ((x + np.roll(x, -1)) * cross).sum() / (6 * area)
        cy = ((y + np.roll(y, -1)) * cross).sum() / (6 * area)
        # a coordinate that is only the centroid's rounding error is 0 (the scene file's
        # plausible lengths start at 1 pm)
        tiny = 1e-12 * float(np.abs(v).max())
        centred = tuple((_snap(float(px - cx), tiny), _snap(float(py - cy), tiny))
                        for px, py in v)
        return cls(centred, thickness, material, "polygon")

    @cached_property
    def points(self) -> NDArray[np.float64]:
        """Vertices as an (n, 2) array."""
        return np.asarray(self.vertices, dtype=float)

    @cached_property
    def edge_lengths(self) -> NDArray[np.float64]:
        """Length of edge i, from vertex i to vertex i+1."""
        d = np.roll(self.points, -1, axis=0) - self.points
        return np.hypot(d[:, 0], d[:, 1])

    @cached_property
    def normals(self) -> NDArray[np.float64]:
        """Outward unit normal of each edge."""
        d = np.roll(self.points, -1, axis=0) - self.points
        n = np.stack([d[:, 1], -d[:, 0]], axis=1)
        return n / self.edge_lengths[:, None]

    @cached_property
    def circumradius(self) -> float:
        """Largest distance from the centroid to a vertex."""
        return float(np.max(np.hypot(self.points[:, 0], self.points[:, 1])))

    def resting_edge(self, angle: float = 0.0) -> int:
        """The edge whose outward normal points most nearly down (-y) with the body turned by
        `angle`: the one on the substrate."""
        s, c = math.sin(angle), math.cos(angle)
        heights = [s * nx + c * ny for nx, ny in self.normals.tolist()]  # floats: a few edges
        return heights.index(min(heights))  # the first lowest, as argmin

    def is_stable_on(self, edge: int) -> bool:
        """Whether the centroid's projection onto edge `edge` falls strictly inside it (the
        object standing on that edge does not tip over a corner)."""
        p0 = self.points[edge]
        d = self.points[(edge + 1) % len(self.points)] - p0
        t = float(-(p0 @ d) / (d @ d))
        return 0.0 < t < 1.0

    def lowest_y(self, pose: Pose) -> float:
        """Height y in W of the body's lowest vertex at `pose` (m); `Pose(theta=a)` gives
        it relative to the centroid with the body turned by a."""
        return float(pose.to_world(self.points)[:, 1].min())

    def face_area(self, edge: int) -> float:
        """Area of the face standing on edge `edge`: edge length times thickness (for eq. (14))."""
        return float(self.edge_lengths[edge] * self.thickness)
