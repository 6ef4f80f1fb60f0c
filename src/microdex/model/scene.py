"""A scene: everything physical about one manipulation, plus the task."""

from __future__ import annotations

from dataclasses import dataclass, field

from microdex.model.body import Body
from microdex.model.camera import CameraSettings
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
from microdex.reprs import deg, html_block, html_table, svg_figure, um


@dataclass(frozen=True)
class Scene:
    """The object, the three identical fingers, contacts, substrate, stages, the task, the
    choices of the physical model and the camera that watches it all."""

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
    camera: CameraSettings = field(default_factory=CameraSettings)
    initial_angle: float = 0.0  # the body's angle at rest (not a scene-file key: a polygon's
    # grip frame, planning/polygon.py, turns the body's vertices and this angle oppositely)

    @property
    def initial_pose(self) -> Pose:
        """The object at rest on the substrate on its lowest edge, centre at `object_x`,
        turned by `initial_angle`."""
        lowest = self.body.lowest_y(Pose(theta=self.initial_angle))
        return Pose(self.object_x, self.substrate.level - lowest, self.initial_angle)

    def substrate_pull_off(self) -> float:
        """Pull-off of the object's resting face from the substrate, eq. (14): f_ad * S."""
        return self.substrate.adhesion * self.body.face_area(
            self.body.resting_edge(self.initial_angle))

    def _rows(self) -> list[tuple[str, str]]:
        f, c, t = self.finger, self.contact, self.task
        dx, dy = t.translation
        grasp = "auto, eq. (2)" if t.grasp_force is None else f"{t.grasp_force * 1e6:.4g} µN"
        return [
            ("object", _body_text(self.body)),
            ("fingers", f"R_d {um(f.radius)}, H_d {um(f.length)}, "
                        f"E {f.young_modulus / 1e9:.4g} GPa, R_e {f.yield_strength / 1e9:.4g} GPa"),
            ("contact", f"μ {c.friction:.3g}, finger pull-off {c.finger_pull_off * 1e6:.4g} µN"),
            ("substrate", f"μ {self.substrate.friction:.3g}, "
                          f"f_ad {self.substrate.adhesion / 1e3:.4g} kPa"),
            ("task", f"rotate {deg(t.rotation)}, translate ({dx * 1e6:.4g}, {dy * 1e6:.4g}) µm, "
                     + ("release" if t.release else "hold") + f", grasp force {grasp}"),
            ("fibre law", self.model.fibre),
        ]

    def __repr__(self) -> str:
        return "Scene(" + "; ".join(f"{k} {v}" for k, v in self._rows()) + ")"

    def _repr_html_(self) -> str:
        """A table of the scene and its object at rest on the substrate (notebooks)."""
        outline = self.initial_pose.to_world(self.body.points)
        x0, x1 = float(outline[:, 0].min()), float(outline[:, 0].max())
        w = x1 - x0
        floor = [(x0 - w / 2, self.substrate.level), (x1 + w / 2, self.substrate.level)]
        figure = svg_figure(polygons=[(outline, "#555555")], paths=[(floor, "#999999")])
        return html_block(html_table(self._rows(), caption="Scene"), figure)


def _body_text(body: Body) -> str:
    edges = body.edge_lengths
    size = (um(float(edges[0])) if body.shape == "square" else
            f"{len(edges)} edges {um(float(edges.min()))}–{um(float(edges.max()))}")
    material = f" {body.material}" if body.material else ""
    return f"{body.shape} {size} × {um(body.thickness)} thick{material}"
