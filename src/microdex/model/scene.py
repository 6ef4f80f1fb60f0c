"""A scene: everything physical about one manipulation, plus the task."""

from __future__ import annotations

from dataclasses import dataclass, field

from microdex.model.body import Body
from microdex.model.parts import (
    ContactParams,
    DesignRange,
    Finger,
    ModelOptions,
    StageLimits,
    StationLayout,
    Substrate,
    Task,
)
from microdex.model.pose import Pose

FINGER_COUNT = 3


@dataclass(frozen=True)
class Scene:
    """The object, the three identical fingers, contacts, substrate, stages, the task and the
    choices of the physical model."""

    body: Body
    finger: Finger = field(default_factory=Finger)
    contact: ContactParams = field(default_factory=ContactParams)
    substrate: Substrate = field(default_factory=Substrate)
    task: Task = field(default_factory=Task)
    stages: StageLimits = field(default_factory=StageLimits)
    station: StationLayout = field(default_factory=StationLayout)
    design_range: DesignRange | None = None
    object_x: float = 0.0
    model: ModelOptions = field(default_factory=ModelOptions)

    @property
    def initial_pose(self) -> Pose:
        """The object at rest on the substrate on its lowest edge, centre at `object_x`."""
        lowest = float(self.body.points[:, 1].min())
        return Pose(self.object_x, self.substrate.level - lowest, 0.0)

    def substrate_pull_off(self) -> float:
        """Pull-off of the object's resting face from the substrate, eq. (14): f_ad * S."""
        return self.substrate.adhesion * self.body.face_area(self.body.resting_edge())
