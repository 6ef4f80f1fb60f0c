"""Pure mechanics: beam stiffness and stress, contact cones and adhesion, polygon geometry,
the finger supports."""

from microdex.mechanics.beam import (
    bending,
    root_stress,
    second_moment,
    stiffness,
)
from microdex.mechanics.contact import (
    CORNER_WIDTH,
    ContactForce,
    corner_pull_off,
    friction_margin,
    holds,
    pull_off,
    split_force,
    sticks,
)
from microdex.mechanics.geometry import (
    Closest,
    circle_distance,
    closest_point,
    edges,
    outward_normals,
    point_distance,
    polygons_overlap,
)
from microdex.mechanics.supports import (
    pair_gaps,
    support_gaps,
    support_templates,
    support_triangles,
)

__all__ = [
    "CORNER_WIDTH",
    "Closest",
    "ContactForce",
    "bending",
    "circle_distance",
    "closest_point",
    "corner_pull_off",
    "edges",
    "friction_margin",
    "holds",
    "outward_normals",
    "pair_gaps",
    "point_distance",
    "polygons_overlap",
    "pull_off",
    "root_stress",
    "second_moment",
    "split_force",
    "sticks",
    "stiffness",
    "support_gaps",
    "support_templates",
    "support_triangles",
]
