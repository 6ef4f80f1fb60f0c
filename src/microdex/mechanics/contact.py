"""Contact forces: normal/tangential split, friction cone with adhesion, pull-off (14)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class ContactForce:
    """A contact force in its local frame: N pushes into the object, T along the edge tangent."""

    normal: float
    tangential: float


def split_force(force: ArrayLike, outward_normal: ArrayLike) -> ContactForce:
    """Split the force of a finger on the object into N = -f.n and T = f.t.

    n is the outward unit normal of the object at the contact and t = n rotated by +90 deg.
    """
    f = np.asarray(force, dtype=float)
    n = np.asarray(outward_normal, dtype=float)
    t = np.array([-n[1], n[0]])
    return ContactForce(float(-f @ n), float(f @ t))


def friction_margin(c: ContactForce, mu: float, adhesion: float = 0.0) -> float:
    """How far inside the cone a contact is: mu (N + A) - |T| (newtons, >= 0 inside)."""
    return mu * (c.normal + adhesion) - abs(c.tangential)


def sticks(c: ContactForce, mu: float, adhesion: float = 0.0) -> bool:
    """Coulomb stick condition with adhesion: |T| <= mu (N + A)."""
    return friction_margin(c, mu, adhesion) >= 0


def holds(c: ContactForce, adhesion: float = 0.0) -> bool:
    """The contact holds while N >= -A (adhesion can pull up to its pull-off)."""
    return c.normal >= -adhesion


def pull_off(surface_force: float, contact_area: float) -> float:
    """Pull-off force F_ad = f_ad * S_contact, eq. (14)."""
    return surface_force * contact_area


CORNER_WIDTH = 1e-6  # m: adhesive width of a diced corner on the substrate (its edge radius)


def corner_pull_off(surface_force: float, thickness: float) -> float:
    """Pull-off of an object's corner on the substrate, eq. (14) on the strip of the
    thickness h by `CORNER_WIDTH`: f_ad h w_c (1 µN for 10 kPa and 100 µm)."""
    return pull_off(surface_force, thickness * CORNER_WIDTH)
