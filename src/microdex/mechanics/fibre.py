"""The fibre's force law: the linear spring of eq. (1) or the tabulated elastica.

A fibre bent in the plane by the vector d = B - F (base minus tip centre) pushes with
f = F(|d|) d / |d|: the load and the deflection of an isotropic fibre lie in one plane through
its axis. The linear law is F = k |d|, k = 3 EI / H^3 (eq. (1)); the elastica
(`microdex.mechanics.elastica`, load at the fibre's end, perpendicular to its axis) is
F = k q |d| with q >= 1 interpolated (cubic Hermite in z = (|d| / H)^2) in a table of exact
solutions. The tip then rises by the table's rise: the root's lever arm is H minus it.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray

from microdex.errors import InputError
from microdex.mechanics.beam import second_moment, stiffness
from microdex.mechanics.elastica import ElasticaState, ElasticaTable, elastica, elastica_table
from microdex.model import FIBRE_LAWS, Finger, Scene

Cubic = tuple[float, float, float, float]


def cubic_pieces(values: tuple[float, ...], slopes: tuple[float, ...],
                 step: float) -> tuple[Cubic, ...]:
    """Per-interval coefficients (c0..c3, in u = (x - x_j) / step) of the cubic Hermite
    interpolant of tabulated values and slopes."""
    out = []
    for j in range(len(values) - 1):
        y0, y1, m0, m1 = values[j], values[j + 1], slopes[j] * step, slopes[j + 1] * step
        out.append((y0, m0, 3 * (y1 - y0) - 2 * m0 - m1, 2 * (y0 - y1) + m0 + m1))
    return tuple(out)


def _hermite_np(values: tuple[float, ...], slopes: tuple[float, ...], step: float,
                x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Cubic Hermite interpolation at an array of x >= 0: (values, slopes); beyond the
    table, the last node's tangent line."""
    v, m = np.asarray(values), np.asarray(slopes) * step
    n = len(v) - 1
    j = np.clip(x / step, 0, n - 1).astype(int)  # clipped before the cast: x may be huge
    u = x / step - j
    u2, u3 = u * u, u * u * u
    y = (2 * u3 - 3 * u2 + 1) * v[j] + (u3 - 2 * u2 + u) * m[j] \
        + (-2 * u3 + 3 * u2) * v[j + 1] + (u3 - u2) * m[j + 1]
    dy = ((6 * u2 - 6 * u) * v[j] + (3 * u2 - 4 * u + 1) * m[j] + (-6 * u2 + 6 * u) * v[j + 1]
          + (3 * u2 - 2 * u) * m[j + 1]) / step
    beyond = x > n * step
    return (np.where(beyond, v[n] + m[n] / step * (x - n * step), y),
            np.where(beyond, m[n] / step, dy))


@dataclass(frozen=True)
class FibreLaw:
    """Force law of one fibre (SI): `kind` "linear" or "elastica", k = 3 EI / H^3, H, R_d."""

    kind: str
    k: float
    length: float
    radius: float
    table: ElasticaTable | None
    pieces: tuple[Cubic, ...] = ()  # the table's q as cubic pieces, for `spring`

    def spring(self, dx: float, dy: float) -> tuple[float, float, float, float]:
        """Force (fx, fy) of the bending d = (dx, dy) and its tangent stiffness
        df/dd = a I + c d d^T, returned as (fx, fy, a, c). Pure floats: the solver's hot path
        (f = k q(z) d with z = |d|^2 / H^2, so c = 2 k q'(z) / H^2)."""
        k = self.k
        t = self.table
        if t is None:
            return k * dx, k * dy, k, 0.0
        inv_h2 = 1.0 / (self.length * self.length)
        x = (dx * dx + dy * dy) * inv_h2 / t.step
        j = int(x)
        pieces = self.pieces
        if j < len(pieces):
            c0, c1, c2, c3 = pieces[j]
            u = x - j
            q = c0 + u * (c1 + u * (c2 + u * c3))
            dq = (c1 + u * (2 * c2 + 3 * u * c3)) / t.step
        else:  # beyond the table (tip slope over 82 deg): its last tangent
            dq = t.dq[-1]
            q = t.q[-1] + dq * (x - len(pieces)) * t.step
        a = k * q
        return a * dx, a * dy, a, 2 * k * dq * inv_h2

    def force(self, bending: ArrayLike) -> NDArray[np.float64]:
        """Force magnitude F of a bending |d| (m), elementwise."""
        d = np.abs(np.asarray(bending, dtype=float))
        if self.table is None:
            return self.k * d
        t = self.table
        return self.k * d * _hermite_np(t.q, t.dq, t.step, (d / self.length) ** 2)[0]

    def bending(self, force: ArrayLike) -> NDArray[np.float64]:
        """Bending |d| (m) that a force magnitude F needs, elementwise (Newton on `force`)."""
        f = np.abs(np.asarray(force, dtype=float))
        d = f / self.k
        if self.table is None:
            return d
        t = self.table
        for _ in range(30):
            z = (d / self.length) ** 2
            q, dq = _hermite_np(t.q, t.dq, t.step, z)
            step = (self.k * d * q - f) / (self.k * (q + 2 * z * dq))
            d = np.maximum(d - step, 0.5 * d)
            if np.all(np.abs(step) <= 1e-13 * np.maximum(d, 1e-12)):
                break
        return np.asarray(d)

    def rise(self, bending: ArrayLike) -> NDArray[np.float64]:
        """How far the tip rises along the fibre's axis (m) at a bending |d| (0 when linear)."""
        d = np.abs(np.asarray(bending, dtype=float))
        if self.table is None:
            return np.zeros_like(d)
        t = self.table
        return self.length * _hermite_np(t.rise, t.drise, t.step, (d / self.length) ** 2)[0]

    def lever(self, bending: ArrayLike) -> NDArray[np.float64]:
        """Lever arm of the tip force about the root: H less the tip rise (m)."""
        return self.length - self.rise(bending)

    def root_stress(self, bending: ArrayLike) -> NDArray[np.float64]:
        """Peak root stress at a bending |d|: sigma = F * lever * R_d / I, eq. (13a)
        (F H R_d / I for the linear law, as `beam.root_stress`)."""
        return np.asarray(self.force(bending) * self.lever(bending) * self.radius
                          / second_moment(self.radius))


def fibre_law(finger: Finger, kind: str = "linear") -> FibreLaw:
    """The force law `kind` ("linear" or "elastica") of `finger`."""
    if kind not in FIBRE_LAWS:
        raise InputError("model.fibre", kind, f"must be one of {', '.join(FIBRE_LAWS)}")
    if kind == "linear":
        return FibreLaw(kind, stiffness(finger), finger.length, finger.radius, None)
    t = elastica_table()
    return FibreLaw(kind, stiffness(finger), finger.length, finger.radius, t,
                    _pieces(t))


@lru_cache(maxsize=2)
def _pieces(t: ElasticaTable) -> tuple[Cubic, ...]:
    return cubic_pieces(t.q, t.dq, t.step)


def elastica_state(force: float, finger: Finger) -> ElasticaState:
    """The exact elastica of `finger` under a tip force (N): dimensionless state."""
    ei = finger.young_modulus * second_moment(finger.radius)
    return elastica(force * finger.length**2 / ei)


def scene_fibre_law(scene: Scene) -> FibreLaw:
    """The force law the scene's `[model] fibre` selects for its fingers."""
    return fibre_law(scene.finger, scene.model.fibre)
