"""Scene files: TOML with units as strings <-> `Scene` (SI floats). Unknown keys are errors."""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from microdex.budgets import active
from microdex.errors import InputError, shown
from microdex.io.text_input import MAX_TOML_BYTES, check_nesting, read_text
from microdex.io.units import MAX_TEXT, format_si, parse_number, parse_quantity
from microdex.model import (
    FINGER_COUNT,
    Body,
    CameraSettings,
    ContactParams,
    DesignRange,
    Finger,
    ModelOptions,
    Scene,
    StageLimits,
    StationLayout,
    Substrate,
    Task,
)


@dataclass(frozen=True)
class Key:
    """One key of a section: its dimension ("number", "text", a unit dimension) and need."""

    dimension: str
    required: bool = False


SCHEMA: dict[str, dict[str, Key]] = {
    "object": {
        "shape": Key("text", True),
        "side": Key("length"),
        "width": Key("length"),
        "height": Key("length"),
        "vertices": Key("points"),
        "thickness": Key("length", True),
        "material": Key("text"),
        "x": Key("length"),
    },
    "fingers": {
        "radius": Key("length", True),
        "length": Key("length", True),
        "young_modulus": Key("pressure", True),
        "yield_strength": Key("pressure", True),
    },
    "contact": {
        "friction": Key("number", True),
        "substrate_friction": Key("number"),
        "substrate_adhesion": Key("pressure", True),
        "finger_pull_off": Key("force"),
    },
    "design": {"side_min": Key("length", True), "side_max": Key("length", True)},
    "task": {
        "rotation": Key("angle"),
        "translation": Key("vector"),
        "grasp_force": Key("force_or_auto"),
        "rotation_force": Key("force"),
        "grasp_margin": Key("number"),
        "max_rotation_step": Key("angle"),
        "release": Key("bool"),
        "release_force": Key("force"),
        "release_strategy": Key("text"),
        "rest_edge": Key("index"),
        "overlap_free_moves": Key("bool"),
        "relax_while_rising": Key("bool"),
        "simultaneous_hand_over": Key("bool"),
        "blend_lift_and_place": Key("bool"),
    },
    "stages": {
        "velocity": Key("velocity"),
        "acceleration": Key("acceleration"),
        "travel": Key("length"),
        "repeatability": Key("length"),
    },
    "station": {
        "support_directions": Key("angles"),
        "support_length": Key("length"),
        "support_half_angle": Key("angle"),
        "park_distance": Key("length"),
        "clearance": Key("length"),
    },
    "model": {"fibre": Key("text"), "face": Key("text")},
    "camera": {
        "rate": Key("number"),
        "latency": Key("time"),
        "noise": Key("number"),
        "blur": Key("number"),
        "magnification": Key("number"),
    },
}
REQUIRED_SECTIONS = ("object", "fingers", "contact")
SHAPES = ("square", "rectangle", "polygon")


def _parse_value(field: str, value: object, dimension: str) -> Any:
    if dimension == "number":
        return parse_number(field, value, plausible=True)
    if dimension == "text":
        if not isinstance(value, str):
            raise InputError(field, value, "must be a string")
        if len(value) > MAX_TEXT:
            raise InputError(field, value[:20] + "...", f"is longer than {MAX_TEXT} characters")
        if not value.isprintable():  # control and format characters, lone surrogates
            raise InputError(field, value, "must be printable text (no control characters)")
        return value
    if dimension == "index":
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise InputError(field, value, "must be a whole number >= 0")
        return value
    if dimension == "bool":
        if not isinstance(value, bool):
            raise InputError(field, value, "must be true or false")
        return value
    if dimension == "angles":
        if not isinstance(value, list) or len(value) != FINGER_COUNT:
            raise InputError(field, value, "must be a list of three angles, e.g. ['-30 deg', ...]")
        return tuple(parse_quantity(f"{field}[{i}]", v, "angle") for i, v in enumerate(value))
    if dimension == "force_or_auto":
        return None if value == "auto" else parse_quantity(field, value, "force")
    if dimension == "vector":
        if not isinstance(value, list) or len(value) != 2:
            raise InputError(field, value, "must be a list of two lengths, e.g. ['100 µm', '0 µm']")
        return tuple(parse_quantity(f"{field}[{i}]", v, "length") for i, v in enumerate(value))
    if dimension == "points":
        if not isinstance(value, list):
            raise InputError(field, value, "must be a list of [x, y] lengths")
        if len(value) > active().vertices:
            raise active().refuse("vertices", len(value), f"{field} ({len(value)} vertices)")
        pts = []
        for i, p in enumerate(value):
            if not isinstance(p, list) or len(p) != 2:
                raise InputError(f"{field}[{i}]", p, "must be a pair of lengths [x, y]")
            pts.append(tuple(parse_quantity(f"{field}[{i}]", c, "length") for c in p))
        return pts
    return parse_quantity(field, value, dimension)


def _name(key: str) -> str:
    """An unknown key or section as it can be shown in a one-line error."""
    return key if key.isidentifier() and len(key) <= 40 else shown(key)


def _section(data: Mapping[str, Any], name: str) -> dict[str, Any]:
    """Parse one section against SCHEMA into a dict of SI values (absent keys left out)."""
    raw = data.get(name)
    if raw is None:
        if name in REQUIRED_SECTIONS:
            raise InputError(f"[{name}]", None, "section is missing")
        return {}
    if not isinstance(raw, dict):
        raise InputError(f"[{name}]", raw, "must be a table")
    keys = SCHEMA[name]
    for k in raw:
        if k not in keys:
            raise InputError(f"{name}.{_name(k)}", raw[k], f"is not a known key of [{name}] "
                             f"(known: {', '.join(keys)})")
    out: dict[str, Any] = {}
    for k, spec in keys.items():
        if k in raw:
            out[k] = _parse_value(f"{name}.{k}", raw[k], spec.dimension)
        elif spec.required:
            raise InputError(f"{name}.{k}", None, "is required")
    return out


def _body(o: dict[str, Any]) -> Body:
    shape, h, material = o["shape"], o["thickness"], o.get("material", "")
    need: dict[str, tuple[str, ...]] = {
        "square": ("side",), "rectangle": ("width", "height"), "polygon": ("vertices",)
    }
    if shape not in need:
        raise InputError("object.shape", shape, f"must be one of {', '.join(SHAPES)}")
    for k in need[shape]:
        if k not in o:
            raise InputError(f"object.{k}", None, f"is required for shape '{shape}'")
    for k in ("side", "width", "height"):
        if k in o and k not in need[shape]:
            raise InputError(f"object.{k}", o[k], f"does not apply to shape '{shape}'")
    if shape == "square":
        return Body.square(o["side"], h, material)
    if shape == "rectangle":
        return Body.rectangle(o["width"], o["height"], h, material)
    return Body.polygon(o["vertices"], h, material)


def scene_from_dict(data: Mapping[str, Any], extra_sections: tuple[str, ...] = ()) -> Scene:
    """Build a Scene from a parsed TOML/JSON mapping; raises InputError naming the field."""
    for name in data:
        if name not in SCHEMA and name not in extra_sections:
            raise InputError(f"[{_name(name)}]", "section", f"is not a known section "
                             f"(known: {', '.join(SCHEMA)})")
    o, f, c = _section(data, "object"), _section(data, "fingers"), _section(data, "contact")
    d, t, s = _section(data, "design"), _section(data, "task"), _section(data, "stages")
    layout = _section(data, "station")
    mu = c["friction"]
    return Scene(
        body=_body(o),
        finger=Finger(**f),
        contact=ContactParams(
            friction=mu, **({"finger_pull_off": c["finger_pull_off"]}
                            if "finger_pull_off" in c else {})
        ),
        substrate=Substrate(friction=c.get("substrate_friction", mu),
                            adhesion=c["substrate_adhesion"]),
        task=Task(**t),
        stages=StageLimits(**s),
        station=StationLayout(**layout),
        design_range=DesignRange(**d) if d else None,
        object_x=o.get("x", 0.0),
        model=ModelOptions(**_section(data, "model")),
        camera=CameraSettings(**_section(data, "camera")),
    )


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a missing, undecodable, too deeply nested or malformed file is an
    InputError naming the file."""
    p = Path(path)
    return parse_toml(read_text(p, MAX_TOML_BYTES), str(p),
                      "is nested too deeply to be a scene file")


def parse_toml(text: str, where: str, too_deep: str = "is nested too deeply") -> dict[str, Any]:
    """Parse TOML text, its nesting checked first (tomllib recurses, and its time is quadratic
    in a dotted key's parts); malformed text is an InputError naming `where`."""
    check_nesting(text, where, "toml")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise InputError(where, None, f"is not valid TOML ({e})") from None
    except RecursionError:  # nesting the bracket count missed
        raise InputError(where, None, too_deep) from None


def load_scene(path: str | Path) -> Scene:
    """Load a scene file (TOML, units as strings) into a Scene in SI units."""
    return scene_from_dict(read_toml(path), extra_sections=("campaign",))


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    """The scene as a scene-file mapping in SI unit strings; `scene_from_dict` inverts it."""
    b, f, c, s, t, st = (scene.body, scene.finger, scene.contact, scene.substrate,
                         scene.task, scene.stages)
    obj: dict[str, Any] = {"shape": b.shape, "thickness": format_si(b.thickness, "length")}
    if b.shape == "square":
        obj["side"] = format_si(float(b.edge_lengths[0]), "length")
    elif b.shape == "rectangle":
        obj["width"] = format_si(float(b.edge_lengths[0]), "length")
        obj["height"] = format_si(float(b.edge_lengths[1]), "length")
    else:
        obj["vertices"] = [[format_si(x, "length"), format_si(y, "length")]
                           for x, y in b.vertices]
    if b.material:
        obj["material"] = b.material
    obj["x"] = format_si(scene.object_x, "length")
    out: dict[str, Any] = {
        "object": obj,
        "fingers": {
            "radius": format_si(f.radius, "length"),
            "length": format_si(f.length, "length"),
            "young_modulus": format_si(f.young_modulus, "pressure"),
            "yield_strength": format_si(f.yield_strength, "pressure"),
        },
        "contact": {
            "friction": c.friction,
            "substrate_friction": s.friction,
            "substrate_adhesion": format_si(s.adhesion, "pressure"),
            "finger_pull_off": format_si(c.finger_pull_off, "force"),
        },
        "task": {
            "rotation": format_si(t.rotation, "angle"),
            "translation": [format_si(v, "length") for v in t.translation],
            "grasp_force": "auto" if t.grasp_force is None else format_si(t.grasp_force, "force"),
            "rotation_force": format_si(t.rotation_force, "force"),
            "grasp_margin": t.grasp_margin,
            "max_rotation_step": format_si(t.max_rotation_step, "angle"),
            "release": t.release,
            "release_force": format_si(t.release_force, "force"),
            "release_strategy": t.release_strategy,
            **({} if t.rest_edge is None else {"rest_edge": t.rest_edge}),
            **({"overlap_free_moves": True} if t.overlap_free_moves else {}),
            **({"relax_while_rising": True} if t.relax_while_rising else {}),
            **({"simultaneous_hand_over": True} if t.simultaneous_hand_over else {}),
            **({"blend_lift_and_place": True} if t.blend_lift_and_place else {}),
        },
        "stages": {
            "velocity": format_si(st.velocity, "velocity"),
            "acceleration": format_si(st.acceleration, "acceleration"),
            "travel": format_si(st.travel, "length"),
            "repeatability": format_si(st.repeatability, "length"),
        },
        "station": {
            "support_directions": [format_si(a, "angle")
                                   for a in scene.station.support_directions],
            "support_length": format_si(scene.station.support_length, "length"),
            "support_half_angle": format_si(scene.station.support_half_angle, "angle"),
            "park_distance": format_si(scene.station.park_distance, "length"),
            "clearance": format_si(scene.station.clearance, "length"),
        },
    }
    out["model"] = {"fibre": scene.model.fibre}
    if scene.model.face != "rigid":  # (the default is left out: files written before it)
        out["model"]["face"] = scene.model.face
    cam = scene.camera
    out["camera"] = {"rate": cam.rate, "latency": format_si(cam.latency, "time"),
                     "noise": cam.noise, "blur": cam.blur, "magnification": cam.magnification}
    if scene.design_range is not None:
        out["design"] = {
            "side_min": format_si(scene.design_range.side_min, "length"),
            "side_max": format_si(scene.design_range.side_max, "length"),
        }
    return out
