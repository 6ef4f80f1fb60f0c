"""Fingers, contacts, substrate, stages: the physical parameters of a scene (SI units)."""

from __future__ import annotations

import math
from dataclasses import dataclass

from microdex.errors import InputError

FINGER_COUNT = 3
"""Fingers of the station (and of every plan, trace and file)."""


def _positive(field: str, value: float) -> None:
    if not value > 0:
        raise InputError(field, value, "must be positive")


def _non_negative(field: str, value: float) -> None:
    if not value >= 0:
        raise InputError(field, value, "must be zero or positive")


@dataclass(frozen=True)
class Finger:
    """A cylindrical carbon fibre: radius R_d, free length H_d (base to contact), E, R_e."""

    radius: float = 3.5e-6
    length: float = 250e-6
    young_modulus: float = 400e9
    yield_strength: float = 4.5e9

    def __post_init__(self) -> None:
        _positive("fingers.radius", self.radius)
        _positive("fingers.length", self.length)
        _positive("fingers.young_modulus", self.young_modulus)
        _positive("fingers.yield_strength", self.yield_strength)


@dataclass(frozen=True)
class ContactParams:
    """Finger/object contact: Coulomb friction mu and pull-off force A_fo (newtons).

    The paper gives no finger/object pull-off; 20 µN is our documented default
    (about a tenth of the substrate pull-off of the paper's 220 µm square).
    """

    friction: float = 0.25
    finger_pull_off: float = 20e-6

    def __post_init__(self) -> None:
        _positive("contact.friction", self.friction)
        _non_negative("contact.finger_pull_off", self.finger_pull_off)


@dataclass(frozen=True)
class Substrate:
    """The substrate: the line y = `level` of the work frame, friction mu_s, adhesion f_ad (Pa)."""

    friction: float = 0.25
    adhesion: float = 10e3
    level: float = 0.0

    def __post_init__(self) -> None:
        _positive("contact.substrate_friction", self.friction)
        _non_negative("contact.substrate_adhesion", self.adhesion)


@dataclass(frozen=True)
class DesignRange:
    """The range of object edge lengths the fingers must serve (paper Table II)."""

    side_min: float
    side_max: float

    def __post_init__(self) -> None:
        _positive("design.side_min", self.side_min)
        _positive("design.side_max", self.side_max)
        if self.side_max < self.side_min:
            raise InputError("design.side_max", self.side_max, "must not be below design.side_min")


RELEASE_STRATEGIES = ("auto", "slide", "press")
"""How the fibres let go of the placed object (planning/release.py, docs/planner.md):
"slide" down the side edges and open (today's), "press" the free finger on the top edge
while the side fibres open, then lift it; "auto" picks from the statics."""


@dataclass(frozen=True)
class Task:
    """What to do with the object: rotate by `rotation` (rad, CCW) and move its centre.

    `grasp_force` is the normal squeeze of each pick-up finger (N); None means "auto",
    from eq. (2)-(3) with `grasp_margin`. `rotation_force` is F_r during rotation.
    `release_strategy` is one of `RELEASE_STRATEGIES`.
    `rest_edge`, when set, is the edge (index in the body's CCW vertex order, edge i from
    vertex i to i+1) the released object is to rest on (planning/polygon.py).
    `overlap_free_moves` runs the idle finger's moves during the strokes where they stay
    clear of the turning object, outside the disc it sweeps or off its polygon at each
    instant (planning/overlap.py), and after the last stroke lets the replaced finger wait
    short of its park and go on during the retract (planning/homeward.py); `relax_while_rising`
    relaxes the grip from the grasp force to F_r while the lift raises the object, in one
    move, instead of after it; `simultaneous_hand_over` lands the free finger and unloads
    the replaced one in one move of a regrasp, instead of one after the other;
    `blend_lift_and_place` squeezes and pulls the object off the substrate in one
    diagonal move, entered moving by the grasping pair run in together (planning/run_in.py),
    runs the rise into the first stroke and the last stroke into the place
    (planning/blend.py).
    """

    rotation: float = 0.0
    translation: tuple[float, float] = (0.0, 0.0)
    grasp_force: float | None = None
    rotation_force: float = 225e-6
    grasp_margin: float = 1.1
    max_rotation_step: float = math.pi / 2
    release: bool = True
    release_force: float = 60e-6
    release_strategy: str = "auto"
    rest_edge: int | None = None
    overlap_free_moves: bool = False
    relax_while_rising: bool = False
    simultaneous_hand_over: bool = False
    blend_lift_and_place: bool = False

    def __post_init__(self) -> None:
        for name in ("overlap_free_moves", "relax_while_rising", "simultaneous_hand_over",
                     "blend_lift_and_place"):
            if not isinstance(getattr(self, name), bool):
                raise InputError(f"task.{name}", getattr(self, name), "must be true or false")
        if self.rest_edge is not None and (isinstance(self.rest_edge, bool)
                                           or not isinstance(self.rest_edge, int)
                                           or self.rest_edge < 0):
            raise InputError("task.rest_edge", self.rest_edge,
                             "must be a whole number >= 0 (an edge index of the object)")
        if self.grasp_force is not None:
            _positive("task.grasp_force", self.grasp_force)
        _positive("task.rotation_force", self.rotation_force)
        _positive("task.release_force", self.release_force)
        if self.release_strategy not in RELEASE_STRATEGIES:
            raise InputError("task.release_strategy", self.release_strategy,
                             f"must be one of {', '.join(RELEASE_STRATEGIES)}")
        if not self.grasp_margin >= 1:
            raise InputError("task.grasp_margin", self.grasp_margin, "must be at least 1")
        if not 0 < self.max_rotation_step <= math.pi / 2 + 1e-12:
            raise InputError("task.max_rotation_step", self.max_rotation_step,
                             "must be in (0, 90 deg]: supports limit a grasp to about pi/2")


FIBRE_LAWS = ("linear", "elastica")
FACE_MODELS = ("rigid", "peel")


@dataclass(frozen=True)
class ModelOptions:
    """Choices of the physical model: the fibre's force law, "linear" (Euler-Bernoulli,
    eq. (1)) or "elastica" (large deflection, `microdex.mechanics.elastica`); the face on
    the substrate, "rigid" (it takes any moment) or "peel" (it peels off about one end past
    the moment its pull-off can take, `sim.modes.face_moment_limit`)."""

    fibre: str = "linear"
    face: str = "rigid"

    def __post_init__(self) -> None:
        if self.fibre not in FIBRE_LAWS:
            raise InputError("model.fibre", self.fibre, f"must be one of {', '.join(FIBRE_LAWS)}")
        if self.face not in FACE_MODELS:
            raise InputError("model.face", self.face, f"must be one of {', '.join(FACE_MODELS)}")


REPEATABILITY_SIGMAS = 4.0
"""A datasheet repeatability spans this many standard deviations of the positioning error
(ISO 230-2: unidirectional repeatability R = 4 s; VDI/DGQ 3441 uses 6 s)."""


@dataclass(frozen=True)
class StageLimits:
    """Per-axis limits of a positioning stage (SmarAct SLC-1730 defaults).

    `repeatability` is the datasheet figure (the paper's 1.5 µm), a spread of the
    positioning error; `sigma` is its standard deviation.
    """

    velocity: float = 1e-3
    acceleration: float = 10e-3
    travel: float = 18e-3
    repeatability: float = 1.5e-6

    def __post_init__(self) -> None:
        _positive("stages.velocity", self.velocity)
        _positive("stages.acceleration", self.acceleration)
        _positive("stages.travel", self.travel)
        _non_negative("stages.repeatability", self.repeatability)

    @property
    def sigma(self) -> float:
        """Standard deviation of the positioning error (m): repeatability / 4, ISO 230-2."""
        return self.repeatability / REPEATABILITY_SIGMAS


@dataclass(frozen=True)
class StationLayout:
    """Where the three fingers' supports point and where idle fingers wait.

    Each finger's base carries a support (the silicon tip holder), modelled as an isosceles
    triangle with its apex at the base, pointing away along `support_directions[i]` (rad,
    work frame), `support_length` long with half-angle `support_half_angle`. Supports lie
    at the fibre roots, one plane for all three: two supports must never overlap. An idle
    finger parks `park_distance` beyond the object's circumradius along its support
    direction. Defaults: finger 1 down-right, finger 2 up, finger 3 down-left.
    """

    support_directions: tuple[float, float, float] = (
        math.radians(-30.0), math.radians(90.0), math.radians(210.0))
    support_length: float = 2e-3
    support_half_angle: float = math.radians(12.0)
    park_distance: float = 80e-6
    clearance: float = 15e-6

    def support_triangle(self, finger: int) -> tuple[tuple[float, float], ...]:
        """The support of finger index `finger` (0-2) relative to its base (m, CCW): the
        apex at the base, the far edge `support_length` away along the support direction
        and 2 L tan(half-angle) wide, so the far corners are L / cos(half-angle) from the
        apex. The one definition used by planner, simulator, renderer, animation and twin."""
        phi, h = self.support_directions[finger], self.support_half_angle
        r = self.support_length / math.cos(h)
        return ((0.0, 0.0), (r * math.cos(phi - h), r * math.sin(phi - h)),
                (r * math.cos(phi + h), r * math.sin(phi + h)))

    def __post_init__(self) -> None:
        if len(self.support_directions) != FINGER_COUNT:
            raise InputError("station.support_directions", self.support_directions,
                             "must list one angle per finger (3)")
        _positive("station.support_length", self.support_length)
        if not 0 < self.support_half_angle < math.pi / 3:
            raise InputError("station.support_half_angle", self.support_half_angle,
                             "must be in (0, 60 deg)")
        _positive("station.park_distance", self.park_distance)
        _positive("station.clearance", self.clearance)
