"""Scene routes: shipped examples by name, uploaded TOML files, edited mappings."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, File, HTTPException, UploadFile
from starlette.concurrency import run_in_threadpool

from microdex.errors import InputError
from microdex.io import read_toml, scene_from_dict, scene_to_dict
from microdex.io.scene_file import parse_toml
from microdex.mechanics import stiffness
from microdex.model import Scene
from microdex.web.json_body import JsonBodyRoute
from microdex.web.models import ExampleInfo, SceneDict, SceneIn, SceneOut
from microdex.web.state import StateDep
from microdex.web.toml_text import table_toml

router = APIRouter(prefix="/api", tags=["scene"], route_class=JsonBodyRoute)
MAX_UPLOAD = 64 * 1024
EXTRA_SECTIONS = ("campaign",)


def default_examples_dir() -> Path:
    """The shipped examples: `microdex/examples` when packaged, else the repository's."""
    here = Path(__file__).resolve().parent.parent
    packaged = here / "examples"
    return packaged if packaged.is_dir() else here.parent.parent / "examples"


def example_files(directory: Path) -> dict[str, Path]:
    """Example name (file stem) → file; names come from the server's own listing only."""
    if not directory.is_dir():
        return {}
    return {p.stem: p for p in sorted(directory.glob("*.toml")) if p.is_file()}


def _title(path: Path) -> str:
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            return line.lstrip("# ").strip()
        if line.strip():
            break
    return path.stem


def parse_scene(data: Any) -> Scene:
    """A Scene from a scene-file mapping (InputError naming the field when bad)."""
    if not isinstance(data, dict):
        raise InputError("scene", type(data).__name__, "must be a mapping of sections")
    return scene_from_dict(data, extra_sections=EXTRA_SECTIONS)


def summary(scene: Scene) -> dict[str, Any]:
    """The main numbers of a scene, for the page (µm, µN, degrees)."""
    b, f, t = scene.body, scene.finger, scene.task
    return {
        "shape": b.shape,
        "material": b.material,
        "edge_lengths_um": [float(e) * 1e6 for e in b.edge_lengths],
        "thickness_um": b.thickness * 1e6,
        "finger_radius_um": f.radius * 1e6,
        "finger_length_um": f.length * 1e6,
        "stiffness_N_per_m": stiffness(f),
        "friction": scene.contact.friction,
        "substrate_pull_off_uN": scene.substrate_pull_off() * 1e6,
        "rotation_deg": math.degrees(t.rotation),
        "translation_um": [v * 1e6 for v in t.translation],
    }


UNITS = {"m": ("µm", 1e6), "N": ("µN", 1e6), "rad": ("deg", 180 / math.pi),
         "m/s": ("mm/s", 1e3), "m/s^2": ("mm/s^2", 1e3)}


def _friendly_value(v: Any) -> Any:
    if isinstance(v, list):
        return [_friendly_value(x) for x in v]
    if not isinstance(v, str) or " " not in v:
        return v
    number, unit = v.split(" ", 1)
    try:
        x = float(number)
    except ValueError:
        return v
    if unit == "Pa":
        unit, scale = ("GPa", 1e-9) if abs(x) >= 1e8 else ("kPa", 1e-3)
    elif unit in UNITS:
        unit, scale = UNITS[unit]
    else:
        return v
    return f"{x * scale:.10g} {unit}"


def friendly(data: dict[str, Any]) -> dict[str, Any]:
    """A scene-file mapping with SI strings rewritten in the units people write (µm, µN,
    GPa / kPa, deg, mm/s): the form the page edits; it parses back to the same scene."""
    return {sec: {k: _friendly_value(v) for k, v in keys.items()}
            for sec, keys in data.items()}


def scene_out(name: str, data: dict[str, Any]) -> SceneOut:
    """Validate a mapping and answer with its normalised form (units as people write)."""
    scene = parse_scene(data)
    campaign = data.get("campaign")
    table = campaign if isinstance(campaign, dict) else None
    return SceneOut(name=name, scene=friendly(scene_to_dict(scene)), summary=summary(scene),
                    campaign=table,
                    campaign_toml=None if table is None else table_toml("campaign", table))


@router.get("/examples", response_model=list[ExampleInfo])
def list_examples(state: StateDep) -> list[ExampleInfo]:
    """The shipped example scenes, by name."""
    return [ExampleInfo(name=n, title=_title(p))
            for n, p in example_files(state.examples_dir).items()]


@router.get("/examples/{name}", response_model=SceneOut)
def get_example(name: str, state: StateDep) -> SceneOut:
    """One shipped example, validated and normalised."""
    files = example_files(state.examples_dir)
    if name not in files:
        raise HTTPException(404, f"example {name[:64]!r} is not one of: {', '.join(files)}")
    return scene_out(name, example_mapping(files[name], files))


def example_mapping(path: Path, files: dict[str, Path]) -> dict[str, Any]:
    """A shipped scene file, or a campaign file's scene (another shipped example, by file
    name) with the campaign file's `[campaign]` table."""
    return with_referenced_scene(read_toml(path), path.name, files)


def with_referenced_scene(data: dict[str, Any], name: str,
                          files: dict[str, Path]) -> dict[str, Any]:
    """A scene mapping as is; a campaign file's (`scene = "FILE"`, no `[object]`) as the
    shipped example it names, with the campaign file's `[campaign]` table."""
    ref = data.get("scene")
    if "object" in data or not isinstance(ref, str):
        return data
    stem = Path(ref).stem
    if Path(ref).name != ref or stem not in files:
        raise InputError(f"{name}: scene", ref,
                         f"must name a shipped example ({', '.join(files)}); "
                         "otherwise upload the scene file itself")
    return {**read_toml(files[stem]), "campaign": data.get("campaign", {})}


def validate_job(name: str, data: dict[str, Any]) -> dict[str, Any]:
    """Worker job: `scene_out` as JSON."""
    return scene_out(name, data).model_dump()


def upload_job(raw: bytes, name: str, examples_dir: Path) -> dict[str, Any]:
    """Worker job: decode, parse and validate an uploaded scene file (or a campaign file
    naming a shipped example), as JSON."""
    data = with_referenced_scene(parse_upload(raw, name), name, example_files(examples_dir))
    return scene_out(name, data).model_dump()


@router.post("/scenes/validate", response_model=SceneOut)
def validate_scene(body: SceneIn, state: StateDep) -> dict[str, Any]:
    """Check an edited scene mapping; the answer is its normalised form."""
    out: dict[str, Any] = state.work.call("scene", state.budgets.scene, validate_job,
                                          "edited", body.scene)
    return out


def parse_upload(raw: bytes, name: str) -> dict[str, Any]:
    """Decode and parse an uploaded scene file (size, UTF-8, TOML), as a mapping."""
    if len(raw) > MAX_UPLOAD:
        raise HTTPException(413, f"scene file {name} exceeds {MAX_UPLOAD // 1024} KiB")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"scene file {name}", None, "is not UTF-8 text") from None
    return parse_toml(text, f"scene file {name}")


@router.post("/scenes/upload", response_model=SceneOut)
async def upload_scene(file: Annotated[UploadFile, File()], state: StateDep) -> dict[str, Any]:
    """Upload a TOML scene file (at most 64 KiB), or a campaign file whose `scene` names a
    shipped example; its name is only displayed."""
    name = Path(file.filename or "scene.toml").name[:64] or "scene.toml"
    raw = await file.read(MAX_UPLOAD + 1)
    if len(raw) > MAX_UPLOAD:
        raise HTTPException(413, f"scene file {name} exceeds {MAX_UPLOAD // 1024} KiB")
    out: dict[str, Any] = await run_in_threadpool(
        state.work.call, "scene file", state.budgets.scene, upload_job, raw, name,
        state.examples_dir)
    return out


def scene_with_task(scene: SceneDict, rotation: str | None,
                    translation: list[str] | None) -> Scene:
    """The scene with the task's rotation / translation replaced when given (unit strings)."""
    data: dict[str, Any] = dict(scene)
    task = dict(data.get("task") or {}) if isinstance(data.get("task"), dict) else \
        data.get("task")
    if rotation is not None or translation is not None:
        if not isinstance(task, dict):
            task = {}
        if rotation is not None:
            task["rotation"] = rotation
        if translation is not None:
            task["translation"] = list(translation)
        data["task"] = task
    return parse_scene(data)
