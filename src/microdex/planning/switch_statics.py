"""Intended equilibrium of the pair switch against the substrate (DESIGN.md §5).

The held square is turned to 45° so that a corner points down and rests on the substrate.
In the planner's object frame the grip is on the left (x = -W/2) and right (x = +W/2) edges;
at theta = +45° the corner down is (-W/2, -H/2), so the left edge is the lower gripped edge
and the right one the upper; at -45° the corner is (+W/2, -H/2) and the roles swap. The free
upper edge is always the top (y = +H/2), the edge opposite it the bottom.

The route (issue 12), with F_r the grip's force and F_s the press of the switch:
`corner_down` the grip rests the corner on the substrate; `switch_land` the free finger
lands on the top edge while the upper gripping finger presses harder by as much, so the
corner's reaction stays vertical; `switch_leave` the lower gripping finger unloads (the
upper one with it, by as much) and leaves: the two upper fingers press the corner with F_s
each, the three-contact state; `switch_land` that finger lands on the bottom edge while the
top one presses harder by as much; `switch_leave` the last old finger leaves. The grip is now
on the top and bottom edges with F_r each.

At every state the corner's reaction is R = -sum f_i (finger forces, eq. (1)); the torque
of the designed normal forces about the corner is balanced by tangential forces in the same
ratio T/N at every pushing finger. Along each piece the forces change linearly between its
end states and every cone is convex, so the end states (and the pull-off instants of the
fingers that leave, N = -A_fo) are the worst samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]

ROLES = ("low", "up", "top", "bottom")


@dataclass(frozen=True)
class SwitchFrame:
    """The square at the corner-down angle: its pose, the corner and each role's edge.

    `edges[role]` = (contact point, outward normal, tangent), work frame (m)."""

    theta: float
    corner: Array  # (2,)
    centre: Array  # (2,)
    edges: dict[str, tuple[Array, Array, Array]]


def switch_frame(half: float, level: float, x: float, sign: int, contacts: dict[str, float]
                 ) -> SwitchFrame:
    """The square of half side `half` at theta = sign * 45° with its lowest corner on the
    substrate line y = `level` at abscissa `x`; `contacts[role]` is each contact's offset
    along its edge from mid-edge (object frame: y on the side edges, x on top and bottom)."""
    th = sign * math.pi / 4
    c, s = math.cos(th), math.sin(th)
    rot = np.array([[c, -s], [s, c]])
    corner_obj = np.array([-sign * half, -half])
    centre = np.array([x, level]) - rot @ corner_obj
    low, up = (-1.0, 1.0) if sign > 0 else (1.0, -1.0)
    geometry = {"low": (np.array([low, 0.0]), np.array([0.0, 1.0])),
                "up": (np.array([up, 0.0]), np.array([0.0, 1.0])),
                "top": (np.array([0.0, 1.0]), np.array([1.0, 0.0])),
                "bottom": (np.array([0.0, -1.0]), np.array([1.0, 0.0]))}
    edges = {}
    for role, (n, t) in geometry.items():
        p = half * n + contacts.get(role, 0.0) * t
        edges[role] = (centre + rot @ p, rot @ n, rot @ t)
    return SwitchFrame(th, np.array([x, level]), centre, edges)


@dataclass(frozen=True)
class CornerState:
    """One intended state: finger forces (work frame) and the corner's reaction."""

    name: str
    normal: dict[str, float]  # N per role in contact (negative: a fibre pulled off)
    force: dict[str, Array]  # f per role, on the object
    reaction: Array  # R = -sum f, the substrate on the corner
    ratio: float  # the common |T|/N (signed by the torque's sense) that balances the torque

    @property
    def corner_normal(self) -> float:
        """The corner's normal force (+y), N_c = -sum f_y."""
        return float(self.reaction[1])

    @property
    def corner_tangential(self) -> float:
        """The corner's tangential force (x)."""
        return float(self.reaction[0])


def corner_state(frame: SwitchFrame, name: str, normal: dict[str, float]) -> CornerState:
    """The equilibrium on the corner for designed normal forces: each pushing finger gets a
    tangential force of ratio * N, each turning the object the same way, that together
    cancel the torque about the corner (the fibres stick);
    a fibre pulled off (N <= 0) carries no friction (the paper's worst case)."""
    torque_n, torque_t = 0.0, 0.0
    sense = {}  # +-1: the tangent direction whose force turns the object positively
    for role, n_force in normal.items():
        p, n, t = frame.edges[role]
        r = p - frame.corner
        f = -n_force * n
        torque_n += r[0] * f[1] - r[1] * f[0]
        arm = r[0] * t[1] - r[1] * t[0]
        sense[role] = 1.0 if arm >= 0 else -1.0
        if n_force > 0:
            torque_t += n_force * abs(arm)
    ratio = -torque_n / torque_t if torque_t else 0.0
    force = {}
    for role, n_force in normal.items():
        _, n, t = frame.edges[role]
        tangential = ratio * n_force * sense[role] if n_force > 0 else 0.0
        force[role] = -n_force * n + tangential * t
    total = np.sum(list(force.values()), axis=0)
    return CornerState(name, dict(normal), force, -total, ratio)


def switch_states(frame: SwitchFrame, grip: float, press: float, pull_off: float
                  ) -> list[CornerState]:
    """The route's states in order, with the pull-off instants of the fibres that leave:
    grip F_r = `grip`, press F_s = `press`, finger pull-off A_fo = `pull_off`."""
    fr, fs, a = grip, press, pull_off
    plan = [
        ("corner_down", {"low": fr, "up": fr}),
        ("switch_land", {"low": fr, "up": fr + fs, "top": fs}),
        ("switch_leave", {"low": -a, "up": fs, "top": fs}),
        ("switch_leave", {"up": fs, "top": fs}),
        ("switch_land", {"up": fs, "top": fs + fr, "bottom": fr}),
        ("switch_leave", {"up": -a, "top": fr, "bottom": fr}),
    ]
    return [corner_state(frame, name, n) for name, n in plan]


def corner_cone(state: CornerState, corner_pull_off: float) -> float:
    """|R_t| / (N_c + A_c): the substrate friction the corner needs (inf if it lifts)."""
    load = state.corner_normal + corner_pull_off
    return abs(state.corner_tangential) / load if load > 0 else math.inf
