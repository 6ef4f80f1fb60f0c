"""Discrete modes and continuous solutions of the quasi-static simulator (internal)."""

from __future__ import annotations

from typing import NamedTuple

# finger/object contact modes
FREE, STICK, SLIP = 0, 1, 2
MODE_NAMES = ("free", "stick", "slip")
# object/substrate modes
STUCK, SLIDING, LIFTED, DROPPED = 0, 1, 2, 3
PIVOT, PIVOT_SLIDING = 4, 5  # on a corner: stuck, or sliding along the substrate (corner.py)
SUBSTRATE_NAMES = ("stuck", "sliding", "lifted", "dropped", "corner", "corner_sliding")


class FingerMode(NamedTuple):
    """Mode of one finger: contact edge (or vertex), stick reference, slip direction.

    On an edge the contact is located by its abscissa s along the edge; on a vertex by
    R_d * phi, phi the direction (work frame) from the vertex to the tip centre (the arc on
    the fibre). While sticking on a vertex phi is constant: the fibre does not spin.
    """

    mode: int = FREE
    edge: int = -1
    s0: float = 0.0  # abscissa along the edge when the stick began (R_d phi on a vertex)...
    th0: float = 0.0  # ...at this object angle: s = s0 - R_d (th - th0) while sticking (6)
    sigma: float = 0.0  # slip direction of the tip relative to the object, +-1 along the edge
    fresh: bool = False  # switched at this instant: skip the slip-reversal test once
    vertex: int = -1  # >= 0: the contact is on this vertex (edge is then -1)


class Modes(NamedTuple):
    """Modes of all contacts; `ax, ay, ath` is the pose held while on the substrate (on a
    corner: the corner's abscissa, the substrate level and the angle)."""

    fingers: tuple[FingerMode, ...]
    sub: int
    sigma_s: float  # sliding direction on the substrate (+-1 along x)
    ax: float
    ay: float
    ath: float
    sub_edge: int  # the edge lying on the substrate
    corner: bool = False  # the corner contact has been reported as a failure
    pivot: int = -1  # the vertex resting on the substrate (PIVOT, PIVOT_SLIDING)


class Sol:
    """One equilibrium: pose, contact abscissae and per-finger forces (NaN when free)."""

    __slots__ = ("N", "T", "cx", "cy", "fx", "fy", "s", "th", "tipx", "tipy", "x", "y")

    def __init__(self, x: float, y: float, th: float, n: int) -> None:
        nan = float("nan")
        self.x, self.y, self.th = x, y, th
        self.s = [nan] * n
        self.fx = [0.0] * n
        self.fy = [0.0] * n
        self.cx = [nan] * n
        self.cy = [nan] * n
        self.tipx = [nan] * n
        self.tipy = [nan] * n
        self.N = [nan] * n
        self.T = [nan] * n

    def force_sum(self) -> tuple[float, float]:
        """Total force of the fingers on the object."""
        return sum(self.fx), sum(self.fy)
