"""Finger gaiting: the pick-up pair, then which finger replaces which, and on which side."""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

from microdex.model import FINGER_COUNT, StationLayout


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def third_finger(a: int, b: int) -> int:
    """The finger (index 0-2) that is neither `a` nor `b`."""
    (other,) = set(range(FINGER_COUNT)) - {a, b}
    return other


def misalignment(layout: StationLayout, finger: int, position_angle: float) -> float:
    """Angle between where a finger sits around the object and where its support points."""
    return abs(_wrap(position_angle - layout.support_directions[finger]))


def _turn_score(layout: StationLayout, left: int, right: int, theta: float,
                dtheta: float) -> float:
    """How far the two fingers' supports turn from pointing away over a turn (worst end)."""
    return max(misalignment(layout, left, math.pi + a) + misalignment(layout, right, a)
               for a in (theta, theta + dtheta / 2, theta + dtheta))


def pickup_orders(layout: StationLayout, dtheta: float) -> list[tuple[int, int]]:
    """(left, right) finger pairs for the pick-up, best first: during the first rotation
    each finger should stay where its support points away from the object."""
    pairs = [(a, b) for a in range(FINGER_COUNT) for b in range(FINGER_COUNT) if a != b]

    def score(p: tuple[int, int]) -> float:
        return _turn_score(layout, p[0], p[1], 0.0, dtheta)

    return sorted(pairs, key=score)


@dataclass(frozen=True)
class RegraspChoice:
    """The free finger replaces the finger on the `left` (or right) edge, landing on the
    `far` side of it (the side away from the ideal contact) or the near one."""

    replace_left: bool
    far_side: bool


def regrasp_orders(layout: StationLayout, theta: float, dtheta: float, left: int, right: int,
                   free: int) -> Iterator[RegraspChoice]:
    """Regrasp choices, best first, scored by the supports' alignment over the next turn."""
    def score(replace_left: bool) -> float:
        new_left, new_right = (free, right) if replace_left else (left, free)
        return _turn_score(layout, new_left, new_right, theta, dtheta)

    for replace_left in sorted((True, False), key=score):
        for far in (False, True):
            yield RegraspChoice(replace_left, far)
