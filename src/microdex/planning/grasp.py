"""Two-finger rolling grasps in the object frame: eqs. (6), (9)-(10), (12) and (20).

In the object frame the grasped edges are x = -L/2 (the "left" edge, outward normal -x)
and x = +L/2 (the "right" edge, +x); contacts are given by their y along those edges.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

Array = NDArray[np.float64]


def rolled_contacts(y_left0: float, y_right0: float, radius: float,
                    dtheta: ArrayLike) -> tuple[Array, Array]:
    """Contacts after the object turned by dtheta while both fibres roll, eq. (9)/(6).

    A fibre does not spin, so relative to the object it rolls by -dtheta: the left
    contact moves by +R_d dtheta along y, the right one by -R_d dtheta.
    """
    d = np.asarray(dtheta, dtype=float)
    return y_left0 + radius * d, y_right0 - radius * d


def grasp_direction(side: float, y_left: ArrayLike, y_right: ArrayLike) -> Array:
    """Unit vector from the left contact to the right one, (..., 2): both forces lie on it, (4)."""
    if isinstance(y_left, float) and isinstance(y_right, float):  # one pair: in floats
        r = (y_right - y_left) / side
        ux = 1 / math.sqrt(1 + r * r)
        return np.array([ux, r * ux])
    yl, yr = np.asarray(y_left, dtype=float), np.asarray(y_right, dtype=float)
    r = (yr - yl) / side
    u = np.empty(r.shape + (2,))
    u[..., 0] = 1 / np.sqrt(1 + r**2)
    u[..., 1] = r * u[..., 0]
    return u


def two_finger_bases(side: float, radius: float, y_left: ArrayLike, y_right: ArrayLike,
                     bending: ArrayLike) -> tuple[Array, Array]:
    """Base positions (object frame) of the left and right fingers, eq. (10a)/(10b).

    The bending epsilon of each fibre points along C1C2 (the forces are opposite and on
    that line, (4)-(5)), so its components are epsilon (1, r)/sqrt(1 + r^2) with
    r = (y_c2 - y_c1)/L; DESIGN.md explains why this, not (10) as printed, is used.
    """
    yl, yr = np.asarray(y_left, dtype=float), np.asarray(y_right, dtype=float)
    eps = np.asarray(bending, dtype=float)[..., None]
    u = grasp_direction(side, yl, yr)
    left_tip = np.stack([np.full_like(yl, -side / 2 - radius), yl], axis=-1)
    right_tip = np.stack([np.full_like(yr, side / 2 + radius), yr], axis=-1)
    return left_tip + eps * u, right_tip - eps * u


def landing_contact(y_partner: float, y_replaced: float, radius: float, dtheta_next: float,
                    on_left: bool, min_gap: float, prefer_far_side: bool) -> float:
    """Where the free finger lands next to the finger it replaces, on the same edge (12).

    It aims at the contact that makes the next rotation's offset symmetric,
    y_new - y_partner = -/+ R_d dtheta, and keeps at least `min_gap` from the replaced
    contact on the chosen side (>= 2 R_d between fibre centres, eq. (8)).
    """
    drift = radius * dtheta_next
    ideal = y_partner - drift if on_left else y_partner + drift
    side_sign = 1.0 if (ideal >= y_replaced) != prefer_far_side else -1.0
    away = float(ideal - y_replaced)
    if abs(away) >= min_gap and (away > 0) - (away < 0) == side_sign:  # its sign
        return float(ideal)
    return float(y_replaced + side_sign * min_gap)


def spring_equilibrium(base: Array, tip: Array, contact: Array, centre: Array,
                       stiffness: float, on: NDArray[np.bool_] | None = None) -> Array:
    """Small displacement (dx, dy, dtheta) of a held object under sticking springs, eq. (20).

    Linearised P = -K^-1 F_ext: `base` is (n_samples, n_fingers, 2) in the work frame for
    the fingers in contact, `tip` and `contact` (n_samples or 1, n_fingers, 2), `centre`
    (n_samples or 1, 2); tips are carried by the object. Returns (n_samples, 3). The lever
    arms of one centre for all samples are reduced once. `on` (n_samples, n_fingers), when
    given, marks the fingers in contact at each sample: the equilibrium of those alone
    (the others' terms are zero, so their sums are those of the touching ones).
    """
    r = tip - centre[:, None, :]
    rc = contact - centre[:, None, :]
    f = stiffness * (base - tip)
    n: int | Array = base.shape[1]
    if on is not None:  # a fibre off at a sample adds nothing there (its terms are +0.0)
        r, rc, f = (np.where(on[..., None], a, 0.0) for a in (r, rc, f))
        n = on.sum(axis=1)
    fx, fy = f[..., 0], f[..., 1]
    rcx, rcy = rc[..., 0], rc[..., 1]
    k = stiffness
    arms = np.concatenate([r, rc], axis=-1).sum(axis=1)  # sums of r_x, r_y, rc_x, rc_y
    # d(force)/d(dx, dy, dtheta) and d(torque)/d(...) for tips moved by (dx - dth ry, dy + dth rx)
    kmat = np.zeros((base.shape[0], 3, 3))
    kmat[:, 0, 0] = kmat[:, 1, 1] = -k * n
    kmat[:, 0, 2] = k * arms[:, 1]
    kmat[:, 1, 2] = -k * arms[:, 0]
    kmat[:, 2, 0] = k * arms[:, 3]
    kmat[:, 2, 1] = -k * arms[:, 2]
    kmat[:, 2, 2] = -k * (rcx * r[..., 0] + rcy * r[..., 1]).sum(axis=1)
    # the lever arms turn with the object: d(tau)/d(theta) gains -sum(rc . f)
    kmat[:, 2, 2] -= (rcx * fx + rcy * fy).sum(axis=1)
    rhs = np.empty((base.shape[0], 3, 1))
    rhs[:, :2, 0] = -f.sum(axis=1)
    rhs[:, 2, 0] = -(rcx * fy - rcy * fx).sum(axis=1)
    return np.asarray(np.linalg.solve(kmat, rhs)[..., 0], dtype=np.float64)
