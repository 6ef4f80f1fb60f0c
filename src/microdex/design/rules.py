"""Finger design rules of the paper, each a pure function of SI floats."""

from __future__ import annotations

import math


def grasp_normal_force_min(pull_off: float, mu: float) -> float:
    """Normal force each of two fingers must apply to lift against the pull-off, eq. (2)."""
    return pull_off / (2 * mu)


def grasp_force_min(pull_off: float, mu: float) -> float:
    """Minimum grasping force magnitude per finger, eq. (3) / (15): F_ad/2 sqrt(1 + 1/mu^2)."""
    return 0.5 * math.sqrt(1 + 1 / mu**2) * pull_off


def grasp_offset_ratio(y_c1: float, y_c2: float, side: float) -> float:
    """Tangent/normal ratio |y_c2 - y_c1| / L of a two-finger grasp, eq. (5); stable if <= mu."""
    return abs(y_c2 - y_c1) / side


def rolling_offset_ratio(y_c1_0: float, y_c2_0: float, radius: float, dtheta: float,
                         side: float) -> float:
    """The ratio of eq. (5) after rolling by dtheta from contacts y_c1_0, y_c2_0, eq. (6)."""
    return abs(y_c2_0 - y_c1_0 - 2 * radius * dtheta) / side


def rotation_max_without_regrasp(mu: float, side: float, radius: float) -> float:
    """Largest rotation (rad) from facing contacts before leaving the cone, eq. (7)."""
    return mu * side / (2 * radius)


def regrasp_feasible(radius: float, side: float, mu: float) -> bool:
    """Finger gaiting keeps both grasps in their cones only if R_d <= L mu, eq. (8)."""
    return radius <= side * mu


def finger_length_max_deflection(young_modulus: float, radius: float, side: float,
                                 grasp_force: float) -> float:
    """Longest fibre whose bending at F_grasping stays admissible, eq. (16a) as printed.

    H_d <= (3 E pi R_d^4 L / (4 F))^(1/3). With k = 3EI/H^3 and I = pi R^4 / 4 this bounds
    the bending by L, not by L/2 as (13b) asks; `bending_limit_length` gives the (13b) value.
    """
    return (3 * young_modulus * math.pi * radius**4 * side / (4 * grasp_force)) ** (1 / 3)


def finger_length_max_yield(yield_strength: float, radius: float, grasp_force: float) -> float:
    """Longest fibre whose root stress at F_grasping stays below R_e, eq. (16b) as printed.

    H_d <= pi R_e R_d^3 / (2 F). Euler-Bernoulli gives sigma = 4 F H / (pi R^3), i.e. half
    this length; `yield_limit_length` gives that value.
    """
    return math.pi * yield_strength * radius**3 / (2 * grasp_force)


def bending_limit_length(young_modulus: float, radius: float, side: float,
                         grasp_force: float) -> float:
    """Longest fibre whose Euler-Bernoulli bending F H^3 / (3 E I) is at most L/2, eq. (13b)."""
    inertia = math.pi * radius**4 / 4
    return (3 * young_modulus * inertia * side / (2 * grasp_force)) ** (1 / 3)


def yield_limit_length(yield_strength: float, radius: float, grasp_force: float) -> float:
    """Longest fibre whose Euler-Bernoulli root stress 4 F H / (pi R^3) is at most R_e, (13a)."""
    return math.pi * yield_strength * radius**3 / (4 * grasp_force)


def finger_radius_max(mu: float, side_min: float) -> float:
    """Largest radius allowing a pi/2 rotation without regrasp on the smallest object, (17)."""
    return mu * side_min / math.pi


def grasp_normal_force_with_errors(pull_off: float, mu: float, stiffness: float,
                                   position_error: float, margin: float = 1.0) -> float:
    """Normal force per finger that lifts against the pull-off despite base errors, from (2).

    A relative error dy between the two fibres' bases along the edges preloads them with
    opposite tangential forces +/- k dy / 2; a relative error dx along the squeeze changes
    both normal forces by k dx / 2. Keeping |T| <= mu N at detachment for |dx|, |dy| up to
    `position_error` needs N >= margin F_ad / (2 mu) + k e (1 / (2 mu) + 1 / 2).
    """
    return margin * pull_off / (2 * mu) + stiffness * position_error * (1 / (2 * mu) + 0.5)


def stage_relative_error(sigma: float, n_sigma: float = 2.0) -> float:
    """Relative positioning error of two stages at n_sigma standard deviations: the
    difference of two independent errors of standard deviation sigma has sqrt(2) sigma."""
    return n_sigma * math.sqrt(2.0) * sigma


def stage_error_margin(stiffness: float, mu: float, position_error: float) -> float:
    """Friction-cone margin mu N - |T| a two-finger grip needs against a relative base error
    e, from (2) and (5): e along the edges adds k e / 2 to |T|, e along the squeeze takes
    k e / 2 from N, so |T| + k e / 2 <= mu (N - k e / 2) needs mu N - |T| >= k e (1 + mu) / 2.
    """
    return stiffness * position_error * (1.0 + mu) / 2.0
