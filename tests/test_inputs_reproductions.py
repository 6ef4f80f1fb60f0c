"""The reproductions of issue 17 (CLI and core), each a named case: bad input ends at once
with one line naming the field or the budget, and exit code 2."""

from __future__ import annotations

import gzip
import json
import math
import os
import stat
import subprocess
import sys
import time
from pathlib import Path

import pytest
from hostile_inputs import (
    EXAMPLE,
    assert_bad_input,
    assert_fast,
    clock,
    invoke,
    plan_doc,
    scene_file,
)

from microdex.budgets import Budgets, parse_budgets
from microdex.errors import InputError
from microdex.io import load_plan
from microdex.io.units import parse_quantity
from microdex.station.station import station_from_url

# -- unit strings: our grammar, no expression evaluation -----------------------------------


@pytest.mark.parametrize("text", ["9**9**9 um", "2**2**2**2**2 um", "10**10**7 um",
                                  "(1+2) um", "1 um**99", "1e999999 um", "nan um", "inf um",
                                  "1 __import__", "0x10 um", "1 um um um um um"])
def test_unit_expressions_are_refused_at_once(text: str) -> None:
    parse_quantity("object.side", "1 um", "length")  # the unit registry is built once, first
    start = clock()
    with pytest.raises(InputError, match=r"object\.side"):
        parse_quantity("object.side", text, "length")
    assert_fast(start, 0.5)


@pytest.mark.parametrize(("text", "dimension", "si"), [
    ("220 um", "length", 220e-6), ("3.5 µm", "length", 3.5e-6), ("1 mm/s", "velocity", 1e-3),
    ("10 mm/s^2", "acceleration", 1e-2), ("10 m/s**2", "acceleration", 10.0),
    ("450 uN", "force", 450e-6), ("10 kPa", "pressure", 1e4), ("400 GPa", "pressure", 4e11),
    ("90 deg", "angle", math.pi / 2), ("-1.5e2 um", "length", -150e-6),
    ("1 m s^-1", "velocity", 1.0), ("2 kg*m/s**2", "force", 2.0), ("0 deg", "angle", 0.0),
])
def test_unit_grammar_accepts_the_scene_units(text: str, dimension: str, si: float) -> None:
    assert parse_quantity("f", text, dimension) == pytest.approx(si, rel=1e-12)


def test_the_cached_unit_definitions_give_the_parsed_ones_values() -> None:
    """The registry read back from pint's cache converts as one that parsed the
    definitions: the same SI bits for the units of scenes and campaigns."""
    import pint

    from microdex.io.units import registry

    parsed = pint.UnitRegistry()
    for text in ("220 um", "3.5 um", "450 uN", "10 kPa", "400 GPa", "0.375 um", "1 mm/s",
                 "10 mm/s**2", "40 uN", "7 GPa", "2.5 ms"):
        v, u = text.split()
        assert (registry().Quantity(float(v), u).to_base_units().magnitude
                == parsed.Quantity(float(v), u).to_base_units().magnitude), text
    assert registry().Quantity(90.0, "deg").to("radian").magnitude == \
        parsed.Quantity(90.0, "deg").to("radian").magnitude


@pytest.mark.parametrize("text", ["90 percent", "5 ppm", "1 sr", "3 count", "2 deg**2"])
def test_a_dimensionless_unit_is_no_angle(text: str) -> None:
    with pytest.raises(InputError, match=r"task\.rotation.*is not an angle"):
        parse_quantity("task.rotation", text, "angle")


@pytest.mark.parametrize(("text", "si"), [("1.5 rad", 1.5), ("100 mrad", 0.1),
                                          ("0.25 turn", math.pi / 2), ("60 arcmin", math.pi / 180)])
def test_every_angle_unit_is_an_angle(text: str, si: float) -> None:
    assert parse_quantity("task.rotation", text, "angle") == pytest.approx(si, rel=1e-12)


def test_cli_unit_expression(tmp_path: Path) -> None:
    res, s = invoke("plan", str(scene_file(tmp_path / "s.toml", object__side="9**9**9 um")))
    assert_bad_input(res, s, "object.side", "9**9**9 um")


# -- absurd magnitudes: refused with the rule, no ZeroDivision/Overflow, no warnings -------


@pytest.mark.parametrize(("key", "value"), [
    ("fingers__radius", "1e-300 um"), ("fingers__young_modulus", "1e-300 GPa"),
    ("task__rotation", "1e300 deg"), ("task__rotation_force", "1e9 N"),
    ("stages__velocity", "1e-30 mm/s"), ("object__side", "1e300 um")])
def test_absurd_magnitudes(tmp_path: Path, key: str, value: str) -> None:
    res, s = invoke("plan", str(scene_file(tmp_path / "s.toml", **{key: value})))
    assert_bad_input(res, s, key.replace("__", "."), "magnitude")


# -- work budgets --------------------------------------------------------------------------


@pytest.mark.parametrize(("key", "value", "budget"), [
    ("task__rotation", "3600 deg", "regrasps"),
    ("task__max_rotation_step", "0.001 deg", "regrasps"),
    ("task__max_rotation_step", "1e-9 deg", "regrasps"),
    ("task__rotation_force", "1e3 N", "samples"),
    ("stages__velocity", "1e-9 mm/s", "duration")])
def test_budgets_refuse_before_the_work(tmp_path: Path, key: str, value: str,
                                       budget: str) -> None:
    res, s = invoke("plan", str(scene_file(tmp_path / "s.toml", **{key: value})))
    assert_bad_input(res, s, f"budget {budget}", "--budget")


def test_twenty_thousand_vertices(tmp_path: Path) -> None:
    ring = [[f"{100 * math.cos(a):.6f} um", f"{100 * math.sin(a):.6f} um"]
            for a in (2 * math.pi * i / 20_000 for i in range(20_000))]
    path = scene_file(tmp_path / "s.toml", object__shape="polygon", object__vertices=ring)
    text = path.read_text().replace('side = "220 um"\n', "")
    path.write_text(text)
    res, s = invoke("plan", str(path))
    assert_bad_input(res, s, "budget vertices", "20000")


def test_a_raised_budget_lets_the_task_through(tmp_path: Path) -> None:
    path = scene_file(tmp_path / "s.toml", task__max_rotation_step="5 deg")  # 35 regrasps
    res, s = invoke("plan", str(path))
    assert_bad_input(res, s, "budget regrasps", "needs 35")
    res, _ = invoke("--budget", "regrasps=40", "plan", str(path))
    assert res.exit_code == 0, res.stderr
    res, s = invoke("--budget", "regrasps", "plan", str(path))
    assert_bad_input(res, s, "--budget", "NAME=VALUE")


def test_budget_option_parsing() -> None:
    b = parse_budgets(["samples=5e5", "duration=7200.5"])
    assert b == Budgets(samples=500_000, duration=7200.5)
    for bad in ("nope=1", "samples=-1", "samples=inf", "samples=x"):
        with pytest.raises(InputError, match="--budget"):
            parse_budgets([bad])


def test_a_scene_file_given_for_a_plan_says_so(tmp_path: Path) -> None:
    """`microdex run --dry-run scene.toml` said "is not JSON (Expecting value, line 1)"."""
    res, s = invoke("run", "--dry-run", str(EXAMPLE))
    assert_bad_input(res, s, str(EXAMPLE), "is a scene file (TOML), not a plan",
                     "microdex plan SCENE -o plan.json")
    other = tmp_path / "p.json"
    other.write_text("{not json", encoding="utf-8")
    res, s = invoke("run", "--dry-run", str(other))
    assert_bad_input(res, s, "is not JSON")


def test_outputs_named_with_bytes_that_are_not_utf8_are_written(tmp_path: Path) -> None:
    """`simulate -o DIR` and `demo` into a folder named b"t\xff" stopped with a traceback:
    Parquet's writer could not encode the file's name."""
    out = tmp_path / os.fsdecode(b"t\xff")
    res, _ = invoke("simulate", str(EXAMPLE), "-o", str(out))
    assert res.exit_code == 0, res.stderr
    assert (out / "samples.parquet").stat().st_size > 0 and (out / "summary.json").exists()
    assert sorted(p.name for p in out.iterdir()) == ["samples.parquet", "summary.json"]


def test_nesting_depth(tmp_path: Path) -> None:
    deep_toml = tmp_path / "deep.toml"
    deep_toml.write_text("a = " + "[" * 600 + "]" * 600 + "\n")
    res, s = invoke("plan", str(deep_toml))
    assert_bad_input(res, s, "budget depth", "600 deep")
    deep_json = tmp_path / "deep.json"
    deep_json.write_text("[" * 1000 + "]" * 1000)
    for cmd in (["simulate"], ["run", "--dry-run"]):
        res, s = invoke(*cmd, str(deep_json))
        assert_bad_input(res, s, "budget depth", "1000 deep")


@pytest.mark.parametrize("text", [
    "a" + ".a" * 20_000 + " = 1\n",  # a dotted key: 16 s of parsing (60,000: 208 s)
    "[fingers" + ".a" * 20_000 + "]\nx = 1\n",  # a table header
    "x = {" + "a." * 20_000 + "a = 1}\n",  # in an inline table
    '"a"' + '."a"' * 20_000 + " = 1\n",  # of quoted parts
])
def test_a_key_dotted_deeper_than_the_budget_is_refused_before_parsing(
        tmp_path: Path, text: str) -> None:
    """tomllib takes time quadratic in a key's parts: a 40 KB scene file took 16 s CPU
    before its one-line error; the bracket count did not see dotted keys."""
    path = tmp_path / "s.toml"
    path.write_text(EXAMPLE.read_text() + text, encoding="utf-8")
    res, s = invoke("plan", str(path))
    assert_bad_input(res, s, "budget depth", "20001 deep")


def test_dotted_keys_and_floats_within_the_budget_are_read(tmp_path: Path) -> None:
    from microdex.io.text_input import nesting_depth

    assert nesting_depth("a.b.c = 1.5\nx = [1.25, 2.5]\n", "toml") == 3
    assert nesting_depth('"a.b.c.d.e" = "1.2.3.4.5" # x.y.z.w\n', "toml") == 1
    assert nesting_depth("[a.b]\nc = {d.e = [[1]]}\n", "toml") == 3  # the deeper of both


@pytest.mark.parametrize(("case", "word"), [("dotted", "budget depth"), ("newline", "'a\\nb'"),
                                            ("long value", "object.shape"),
                                            ("long section", "is not a known section")])
def test_errors_stay_one_short_line(tmp_path: Path, case: str, word: str) -> None:
    path = tmp_path / "s.toml"
    example = EXAMPLE.read_text()
    if case == "long value":
        scene_file(path, object__shape="x" * 1_000_000)
    else:
        path.write_text(example + {
            "dotted": "[fingers." + ".".join(["a"] * 3000) + "]\nx = 1\n",  # no brackets
            "newline": '[object.dummy]\n"a\\nb" = 1\n',
            "long section": "[" + "x" * 100_000 + "]\n"}[case])
    res, s = invoke("plan", str(path))
    line = assert_bad_input(res, s, word)
    assert len(line) < 400


def test_zero_rotation_plan_is_written_and_loads(tmp_path: Path) -> None:
    out = tmp_path / "p.json"
    res, _ = invoke("plan", str(scene_file(tmp_path / "s.toml", task__rotation="0 deg")),
                    "-o", str(out))
    assert res.exit_code == 0, res.stderr
    checks = json.loads(out.read_text())["checks"]
    assert all(math.isfinite(c["value"]) and math.isfinite(c["limit"]) for c in checks)
    assert load_plan(out).samples.t.size > 2


# -- plan files ----------------------------------------------------------------------------


def _write(path: Path, doc: object) -> Path:
    path.write_text(json.dumps(doc))
    return path


def _mutated(**samples: object) -> dict:
    d = plan_doc()
    d["samples"].update(samples)
    return d


def plan_cases() -> dict[str, tuple[object, str]]:
    """Named bad plan documents and a word of their error."""
    d = plan_doc()
    t = d["samples"]["t"]
    base = d["samples"]["base"]
    gait5 = plan_doc()
    gait5["gait"] = 5
    return {
        "t is 5": (_mutated(t=5), "samples.t"),
        "t is null": (_mutated(t=None), "samples.t"),
        "gait is 5": (gait5, "gait"),
        "t is text": (_mutated(t=["0", *t[1:]]), "samples.t[0]"),
        "t has a bool": (_mutated(t=[False, *t[1:]]), "samples.t[0]"),
        "times x1e6": (_mutated(t=[x * 1e6 for x in t]), "budget duration"),
        "times offset by 1e300": (_mutated(t=[x + 1e300 for x in t]), "strictly increase"),
        "times reversed": (_mutated(t=t[::-1]), "strictly increase"),
        "times squeezed x1e-3": (_mutated(t=[x * 1e-3 for x in t]), "stages.velocity"),
        "bases at 1e300 m": (_mutated(base=[[[v + 1e300 for v in f] for f in s]
                                            for s in base]), "travel"),
        "bases beyond the travel": (_mutated(base=[[[v + 0.012 for v in f] for f in s]
                                                   for s in base]), "travel"),
        "base ragged": (_mutated(base=[*base[:-1], [[0.0, 0.0]]]), "samples.base"),
        "base short": (_mutated(base=base[:-1]), "samples.base"),
    }


@pytest.mark.parametrize("name", list(plan_cases()))
def test_bad_plan_files(tmp_path: Path, name: str) -> None:
    doc, word = plan_cases()[name]
    path = _write(tmp_path / "p.json", doc)
    for cmd in (["simulate"], ["run", "--dry-run"]):
        res, s = invoke(*cmd, str(path))
        assert_bad_input(res, s, word)


def test_five_thousand_digit_integer(tmp_path: Path) -> None:
    text = json.dumps(plan_doc())
    start = text.index('"t": [') + len('"t": [')
    end = text.index(",", start)
    path = tmp_path / "p.json"
    path.write_text(text[:start] + "7" * 5000 + text[end:])
    for cmd in (["simulate"], ["run", "--dry-run"]):
        res, s = invoke(*cmd, str(path))
        assert_bad_input(res, s, "5000 digits")


@pytest.mark.parametrize("kind", ["binary", "utf-16", "latin-1", "gzip"])
def test_undecodable_plan_files(tmp_path: Path, kind: str) -> None:
    text = json.dumps(plan_doc()).replace("silicon", "silicón")
    data = {"binary": bytes(range(256)), "utf-16": text.encode("utf-16"),
            "latin-1": text.encode("latin-1"), "gzip": gzip.compress(text.encode())}[kind]
    path = tmp_path / "p.json"
    path.write_bytes(data)
    word = {"binary": "binary", "utf-16": "UTF-16", "latin-1": "not UTF-8",
            "gzip": "gzip"}[kind]
    for cmd in (["simulate"], ["run", "--dry-run"], ["run"]):
        res, s = invoke(*cmd, str(path))
        assert_bad_input(res, s, word)
    toml = tmp_path / "s.toml"
    toml.write_bytes(data)
    res, s = invoke("plan", str(toml))
    assert_bad_input(res, s, word)


def test_a_good_plan_file_still_runs(tmp_path: Path) -> None:
    path = _write(tmp_path / "p.json", plan_doc())
    res, _ = invoke("run", str(path), "--dry-run")
    assert res.exit_code == 0 and "plan valid" in res.stdout, res.stderr


# -- station URLs --------------------------------------------------------------------------


@pytest.mark.parametrize("url", ["mcs://127.0.0.1:99999", "mcs://127.0.0.1:abc", "mcs://[::1",
                                 "mcs2://127.0.0.1:0"])
def test_malformed_station_urls(tmp_path: Path, url: str) -> None:
    with pytest.raises(InputError, match="station URL"):
        station_from_url(url)
    res, s = invoke("run", str(_write(tmp_path / "p.json", plan_doc())), "--station", url)
    assert_bad_input(res, s, "station URL", url)


# -- outputs that cannot be written --------------------------------------------------------


def test_unwritable_outputs(tmp_path: Path) -> None:
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    target = blocker / "out"
    plan_path = _write(tmp_path / "p.json", plan_doc())
    for args in (["demo", "--runs", str(target)],
                 ["plan", str(EXAMPLE), "-o", str(target / "plan.json")],
                 ["simulate", str(plan_path), "-o", str(target)],
                 ["run", str(plan_path), "--log", str(target / "run.jsonl")]):
        res, s = invoke(*args)
        line = assert_bad_input(res, s, str(blocker))
        assert "a-file" in line
    assert blocker.read_text() == "not a folder"


def test_plan_output_into_a_folder_is_one_line(tmp_path: Path) -> None:
    """The target is a folder: refused (before the plan: it failed after it); nothing is left."""
    (tmp_path / "out.json").mkdir()
    res, _ = invoke("plan", str(EXAMPLE), "-o", str(tmp_path / "out.json"))
    assert res.exit_code == 2 and res.stderr.count("\n") == 1, res.stderr
    assert "out.json" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]  # no temporary file


def test_an_output_that_is_no_regular_file_is_left_alone(tmp_path: Path) -> None:
    """`-o` naming a pipe (or, for root, /dev/full or /dev/stdout) was replaced by a
    regular file: the rename of the atomic write took the device node's place."""
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    for args in (["plan", str(EXAMPLE), "-o", str(fifo)],
                 ["calibrate", "--grid", "3x3", "-o", str(fifo)]):
        res, s = invoke(*args)
        assert_bad_input(res, s, str(fifo), "not a regular file")
        assert stat.S_ISFIFO(fifo.lstat().st_mode)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["pipe"]  # no temporary file


def test_an_output_symlink_is_written_through(tmp_path: Path) -> None:
    """The link stays a link; the file it names gets the plan (it was the link that was
    replaced); a dangling link into a missing folder is refused, no folder made."""
    (tmp_path / "plans").mkdir()
    link = tmp_path / "latest.json"
    link.symlink_to(tmp_path / "plans" / "p.json")
    res, _ = invoke("plan", str(EXAMPLE), "-o", str(link))
    assert res.exit_code == 0, res.stderr
    assert link.is_symlink() and load_plan(tmp_path / "plans" / "p.json").samples.t.size > 2
    dangling = tmp_path / "dangling.json"
    dangling.symlink_to(tmp_path / "missing" / "p.json")
    res, s = invoke("plan", str(EXAMPLE), "-o", str(dangling))
    assert_bad_input(res, s, str(dangling))
    assert not (tmp_path / "missing").exists() and dangling.is_symlink()


# -- a few as real processes ---------------------------------------------------------------


@pytest.mark.parametrize("case", ["unit expression", "gzip plan", "station port"])
def test_as_subprocess(tmp_path: Path, case: str) -> None:
    plan_path = _write(tmp_path / "p.json", plan_doc())
    gz = tmp_path / "g.json"
    gz.write_bytes(gzip.compress(plan_path.read_bytes()))
    args = {"unit expression": ["plan", str(scene_file(tmp_path / "s.toml",
                                                        object__side="10**10**7 um"))],
            "gzip plan": ["run", str(gz)],
            "station port": ["run", str(plan_path), "--station", "mcs://127.0.0.1:99999"]}[case]
    start = time.perf_counter()
    exe = Path(sys.executable).parent / "microdex"
    proc = subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=120)
    # a fresh interpreter imports numpy, pint and typer first: allow for that on a busy
    # machine, but far less than the unbounded work these inputs caused
    assert time.perf_counter() - start < 60
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("error: "), proc.stderr


def test_a_pipe_nobody_writes_is_read_as_empty(tmp_path: Path) -> None:
    """Opening a named pipe waited for a writer forever; a pipe that is written still is
    read (`microdex plan /dev/stdin`, process substitution)."""
    fifo = tmp_path / "scene.toml"
    os.mkfifo(fifo)
    exe = Path(sys.executable).parent / "microdex"
    proc = subprocess.run([str(exe), "design", str(fifo)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 2 and proc.stderr == "error: [object] section is missing\n"
    proc = subprocess.run([str(exe), "design", "/dev/stdin"], input=EXAMPLE.read_text(),
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and "(2)" in proc.stdout, proc.stderr


def test_an_endless_input_file_is_refused_after_a_bounded_read() -> None:
    from microdex.io.text_input import MAX_INPUT_BYTES, read_text

    with pytest.raises(InputError, match=rf"/dev/zero is larger than {MAX_INPUT_BYTES >> 20} MiB"):
        read_text("/dev/zero")


def test_a_file_name_with_a_nul_byte_is_one_line(tmp_path: Path) -> None:
    """A campaign file's `scene` is a path taken from a file: it may hold a NUL byte."""
    campaign = tmp_path / "c.toml"
    campaign.write_text('scene = "paper\\u0000.toml"\n')
    res, s = invoke("campaign", str(campaign), "-o", str(tmp_path / "out"))
    assert_bad_input(res, s, "NUL")
    assert not (tmp_path / "out").exists()


def test_a_converted_value_is_shown_without_the_conversions_rounding(tmp_path: Path) -> None:
    """"-220 um" is -0.00021999999999999998 m after the unit conversion: the error shows
    -0.00022, the value the user wrote, in SI."""
    res, cpu = invoke("plan", str(scene_file(tmp_path / "s.toml", object__side="-220 um")))
    line = assert_bad_input(res, cpu, "object.side")
    assert "object.side: -0.00022 must be positive" in line, line
