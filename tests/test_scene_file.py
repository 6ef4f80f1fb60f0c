"""Scene files: the examples load, round trip, and malformed files give one-line errors."""

import math
from pathlib import Path

import pytest
from typer.testing import CliRunner

from microdex.cli import app
from microdex.errors import InputError
from microdex.io import load_scene, scene_from_dict, scene_to_dict
from microdex.model import Task


def test_paper_220_in_si(paper_220) -> None:
    assert paper_220.body.edge_lengths == pytest.approx([220e-6] * 4, rel=1e-12)
    assert paper_220.body.thickness == pytest.approx(100e-6)
    assert paper_220.finger.radius == pytest.approx(3.5e-6)
    assert paper_220.finger.young_modulus == pytest.approx(400e9)
    assert paper_220.substrate.adhesion == pytest.approx(10e3)
    assert paper_220.contact.finger_pull_off == pytest.approx(20e-6)
    assert paper_220.task.rotation == pytest.approx(math.pi)
    assert paper_220.task.grasp_force == pytest.approx(450e-6)
    assert paper_220.initial_pose.y == pytest.approx(110e-6)


@pytest.mark.parametrize("name", ["paper_220um", "paper_design", "su8_400um"])
def test_examples_round_trip(examples_dir: Path, name: str) -> None:
    s = load_scene(examples_dir / f"{name}.toml")
    assert scene_from_dict(scene_to_dict(s)) == s


def test_auto_grasp_force(paper_design) -> None:
    assert paper_design.task.grasp_force is None


BASE = """
[object]
shape = "square"
side = "220 um"
thickness = "100 um"

[fingers]
radius = "3.5 um"
length = "250 um"
young_modulus = "400 GPa"
yield_strength = "4.5 GPa"

[contact]
friction = 0.25
substrate_adhesion = "10 kPa"
"""

BAD = {
    "missing section": (BASE.split("[contact]")[0], "[contact]"),
    "negative length": (BASE.replace('"3.5 um"', '"-3.5 um"'), "fingers.radius"),
    "length in kg": (BASE.replace('"220 um"', '"220 kg"'), "object.side"),
    "unknown key": (BASE + "colour = 3\n", "contact.colour"),
    "unknown section": (BASE + "[wibble]\na = 1\n", "[wibble]"),
    "not TOML": ("this is = = not toml", "not valid TOML"),
    "no unit": (BASE.replace('"100 um"', "100"), "object.thickness"),
    "bad shape": (BASE.replace('"square"', '"blob"'), "object.shape"),
    "garbage unit": (BASE.replace('"250 um"', '"250 wombats"'), "fingers.length"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_malformed_scene_one_line_exit_2(tmp_path: Path, case: str) -> None:
    text, field = BAD[case]
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(InputError):
        load_scene(p)
    res = CliRunner().invoke(app, ["design", str(p)])
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1, res.stderr
    assert field in lines[0]
    assert "Traceback" not in res.output


def test_good_base_loads(tmp_path: Path) -> None:
    p = tmp_path / "ok.toml"
    p.write_text(BASE)
    s = load_scene(p)
    assert s.substrate.friction == 0.25  # defaults to the finger friction
    assert s.task.rotation == 0.0


@pytest.mark.parametrize("name", ["overlap_free_moves", "relax_while_rising",
                                  "simultaneous_hand_over", "blend_lift_and_place"])
def test_a_task_switch_is_true_or_false_and_written_back_only_when_set(paper_220,
                                                                        name: str) -> None:
    with pytest.raises(InputError, match=rf"task\.{name}.*true or false"):
        Task(**{name: "yes"})
    data = scene_to_dict(paper_220)
    assert name not in data["task"]  # the default writes nothing new
    data["task"][name] = 1
    with pytest.raises(InputError, match=rf"task\.{name}.*true or false"):
        scene_from_dict(data)
    data["task"][name] = True
    again = scene_from_dict(data)
    assert getattr(again.task, name) is True
    assert scene_to_dict(again)["task"][name] is True
