"""Inextensible elastica of a cantilever fibre under a dead tip load perpendicular to its axis.

The fibre (length H, flexural rigidity EI) is clamped at its base along its axis z and loaded
at its free end (arc length H) by a force F perpendicular to the undeformed axis, in the plane
of manipulation. With theta(s) the slope from z, EI theta'' = -F cos(theta), theta(0) = 0,
theta'(H) = 0. Writing p = sin(theta_tip) and sin(theta) = p (1 - t^2) removes the integrable
singularity at the tip, and the exact solution is, with c(t) = sqrt(1 - p^2 (1 - t^2)^2),

    I0 = int_0^1 dt / c,  I1 = int_0^1 p (1 - t^2) / c dt,
    alpha = F H^2 / (EI) = 2 p I0^2,   deflection / H = I1 / I0,   axial reach / H = 1 / I0,

so the tip rises (shortens along z) by H (1 - 1 / I0). The integrands are smooth for p < 1:
Gauss-Legendre quadrature gives them to machine precision. For small loads alpha -> 2 p,
deflection -> alpha H / 3, the Euler-Bernoulli cantilever of eq. (1).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

from microdex.errors import InputError

Array = NDArray[np.float64]

_NODES = 400  # Gauss-Legendre nodes: converged to 1e-15 up to p = 0.99
P_MAX = 0.99  # largest tip slope sine tabulated (82 deg)


@lru_cache(maxsize=1)
def _quadrature() -> tuple[Array, Array]:
    x, w = np.polynomial.legendre.leggauss(_NODES)
    return (x + 1) / 2, w / 2


def _integrals(p: Array) -> tuple[Array, Array, Array, Array]:
    """I0, I1 and their derivatives by p, for an array of p in [0, 1)."""
    t, w = _quadrature()
    pp = np.asarray(p, dtype=float)[:, None]
    u = 1 - t * t
    c2 = 1 - pp * pp * u * u
    c = np.sqrt(c2)
    i0 = (w / c).sum(axis=1)
    i1 = (w * pp * u / c).sum(axis=1)
    di0 = (w * pp * u * u / (c2 * c)).sum(axis=1)
    di1 = (w * (u / c + pp * pp * u**3 / (c2 * c))).sum(axis=1)
    return i0, i1, di0, di1


@dataclass(frozen=True)
class ElasticaState:
    """The exact elastica at one load, dimensionless: alpha = F H^2 / EI, the tip's
    deflection and rise as fractions of H, the tip slope (rad)."""

    alpha: float
    deflection: float
    rise: float
    slope: float


def elastica_at_slope(p: float) -> ElasticaState:
    """The exact elastica whose tip slope is asin(p), 0 <= p < 1."""
    if not 0 <= p < 1:
        raise InputError("p", p, "must be in [0, 1): the sine of the tip slope")
    i0, i1, _, _ = _integrals(np.array([p]))
    return ElasticaState(float(2 * p * i0[0] ** 2), float(i1[0] / i0[0]),
                         float(1 - 1 / i0[0]), math.asin(p))


def elastica(alpha: float) -> ElasticaState:
    """The exact elastica under the load alpha = F H^2 / EI (Newton on the tip slope)."""
    if not (alpha >= 0 and math.isfinite(alpha)):
        raise InputError("alpha", alpha, "must be a finite load F H^2 / EI >= 0")
    if alpha == 0:
        return ElasticaState(0.0, 0.0, 0.0, 0.0)
    p = min(alpha / 2, 0.9)
    for _ in range(60):
        i0, _, di0, _ = _integrals(np.array([p]))
        f = 2 * p * i0[0] ** 2 - alpha
        df = 2 * i0[0] ** 2 + 4 * p * i0[0] * di0[0]
        step = f / df
        p = min(max(p - step, 0.5 * p), 0.5 * (p + 1))
        if abs(step) < 1e-15:
            break
    if p >= P_MAX:
        raise InputError("alpha", alpha, f"is beyond the tabulated range (tip slope "
                         f"{math.degrees(math.asin(P_MAX)):.0f} deg)")
    return elastica_at_slope(p)


_NEWTON_STEPS = 50  # the table's nodes are the 50th Newton iterates


def _newton_iterate(rho: Array, p: Array, steps: int) -> Array:
    """The `steps`-th iterate of Newton on rho(p) = I1 / I0 at every node at once, from `p`.

    Converged nodes go on alternating in their last bits (cycles of 2 and 3 iterates at
    step 0.002): once the whole state repeats an earlier one, the iterates cycle, and the
    `steps`-th is read off the cycle instead of computed (15 iterates instead of 50)."""
    seen: dict[bytes, int] = {}
    states: list[Array] = []
    for k in range(steps + 1):
        key = p.tobytes()
        if key in seen:
            start = seen[key]
            return states[start + (steps - start) % (k - start)]
        seen[key] = k
        states.append(p)
        if k == steps:
            break
        i0, i1, di0, di1 = _integrals(p)
        dr = (di1 * i0 - i1 * di0) / (i0 * i0)
        p = np.clip(p - (i1 / i0 - rho) / dr, 0.0, P_MAX)
    return p


@dataclass(frozen=True)
class ElasticaTable:
    """The elastica on a uniform grid of z = rho^2, rho = deflection / H (q and the rise are
    even in rho, smooth in z, and z needs no square root in the solver's loop).

    At each node: q = alpha / (3 rho) (the stiffening over the linear law, 1 at rest), the
    tip rise / H, and their derivatives by z, for cubic Hermite interpolation.
    """

    step: float
    q: tuple[float, ...]
    dq: tuple[float, ...]
    rise: tuple[float, ...]
    drise: tuple[float, ...]

    @property
    def z_max(self) -> float:
        """Largest tabulated z = (deflection / H)^2."""
        return self.step * (len(self.q) - 1)


@lru_cache(maxsize=1)
def elastica_table(step: float = 0.002) -> ElasticaTable:
    """Tabulate the exact elastica from rest to tip slope asin(P_MAX) (Newton per node)."""
    i0m, i1m, _, _ = _integrals(np.array([P_MAX]))
    z = np.arange(0.0, float(i1m[0] / i0m[0]) ** 2, step)
    rho = np.sqrt(z)
    p = _newton_iterate(rho, np.clip(1.5 * rho, 0.0, P_MAX), _NEWTON_STEPS)
    i0, i1, di0, di1 = _integrals(p)
    dz = 2 * rho * (di1 * i0 - i1 * di0) / (i0 * i0)  # d z / d p
    # q = 2 p I0^3 / (3 I1); at rest q = 1 + 36/35 z + ... and the rise 3/5 z + ...
    with np.errstate(invalid="ignore", divide="ignore"):
        q = np.where(p > 0, 2 * p * i0**3 / (3 * i1), 1.0)
        dqdp = (2 * i0**3 + 6 * p * i0 * i0 * di0) / (3 * i1) - q * di1 / i1
        dq = np.where(p > 0, dqdp / dz, 36 / 35)
        drise = np.where(p > 0, di0 / (i0 * i0) / dz, 3 / 5)
    rise = 1 - 1 / i0
    return ElasticaTable(step, tuple(q.tolist()), tuple(dq.tolist()), tuple(rise.tolist()),
                         tuple(drise.tolist()))
