"""The plan's gait summary: the pick-up pair, the regrasps, the rotation steps and the grasp
force, typed; its JSON form is the plan file's `gait` object (keys unchanged)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class GaitRegrasp:
    """Finger `new` takes over from finger `replaces` (1-3) on the `edge` edge, at object
    angle `theta_deg` (degrees, as in the file); edge and angle may be absent in a file."""

    new: int
    replaces: int
    edge: str | None = None
    theta_deg: float | None = None

    def to_json(self) -> dict[str, Any]:
        """The plan file's regrasp entry."""
        out: dict[str, Any] = {"new": self.new, "replaces": self.replaces}
        if self.edge is not None:
            out["edge"] = self.edge
        if self.theta_deg is not None:
            out["theta_deg"] = self.theta_deg
        return out


@dataclass(frozen=True)
class GripPair:
    """A polygon's gripped edges (right, left: edge indices in the body's CCW order), the
    angle between their outward normals and its misalignment from antipodal (degrees)."""

    edges: tuple[int, int]
    angle_deg: float
    misalignment_deg: float

    @classmethod
    def from_json(cls, pair: Mapping[str, Any]) -> GripPair:
        """The pair of a plan file's `gait.grip_pair`, already checked (io.plan_file)."""
        right, left = pair["edges"]
        return cls((int(right), int(left)), float(pair["angle_deg"]),
                   float(pair["misalignment_deg"]))

    def to_json(self) -> dict[str, Any]:
        """The plan file's `gait.grip_pair` object."""
        return {"edges": list(self.edges), "angle_deg": self.angle_deg,
                "misalignment_deg": self.misalignment_deg}


@dataclass(frozen=True)
class GaitSummary:
    """How the plan holds the object: the pick-up fingers (1-3), each regrasp in order, the
    rotation steps (degrees), the normal grasp force per pick-up finger (N, eq. (2);
    None when a file gives none) and, for a polygon, the gripped edge pair."""

    pickup: tuple[int, ...] = ()
    regrasps: tuple[GaitRegrasp, ...] = ()
    rotation_steps_deg: tuple[float, ...] = ()
    grasp_force: float | None = None
    grip_pair: GripPair | None = None

    @classmethod
    def from_json(cls, gait: Mapping[str, Any]) -> GaitSummary:
        """The summary of a plan file's `gait` object, already checked (io.plan_file)."""
        regrasps = tuple(GaitRegrasp(int(r["new"]), int(r["replaces"]), r.get("edge"),
                                     None if "theta_deg" not in r else float(r["theta_deg"]))
                         for r in gait.get("regrasps", []))
        force, pair = gait.get("grasp_force_N"), gait.get("grip_pair")
        return cls(tuple(int(f) for f in gait.get("pickup", [])), regrasps,
                   tuple(float(s) for s in gait.get("rotation_steps_deg", [])),
                   None if force is None else float(force),
                   None if pair is None else GripPair.from_json(pair))

    def to_json(self) -> dict[str, Any]:
        """The plan file's `gait` object."""
        out: dict[str, Any] = {"pickup": list(self.pickup),
                               "regrasps": [r.to_json() for r in self.regrasps],
                               "rotation_steps_deg": list(self.rotation_steps_deg)}
        if self.grasp_force is not None:
            out["grasp_force_N"] = self.grasp_force
        if self.grip_pair is not None:
            out["grip_pair"] = self.grip_pair.to_json()
        return out
