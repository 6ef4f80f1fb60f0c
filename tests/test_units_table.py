"""The units scene files use are converted without pint (io/units.py `_TABLE`): the same
floats as pint's to the bit, and no pint in a process that reads only those."""

from __future__ import annotations

import random
import struct
import subprocess
import sys

import pytest

from microdex.errors import InputError
from microdex.io import units
from microdex.io.units import _QUANTITY, _TABLE, _by_pint, _by_table, parse_quantity

random.seed(15)
NUMBERS = ["220", "3.5", "0.1", "1", "450", "1e-3", "12.34", "+7.", "-.25", "1E3", "0", "-0",
           "-0.0e-5", "1e-320", "-4.9e-324", "1e308", "1e9999",
           *(repr(random.uniform(0, 1000)) for _ in range(120)),
           *(f"{random.randint(1, 10**6)}e{random.randint(-6, 6)}" for _ in range(60))]


@pytest.mark.parametrize("unit", sorted(_TABLE))
def test_a_table_unit_gives_pints_float_to_the_bit(unit: str) -> None:
    dimension = _TABLE[unit][0]
    for number in NUMBERS:
        m = _QUANTITY.fullmatch(f"{number} {unit}")
        assert m is not None
        table, pint = _by_table(number, unit, dimension), _by_pint("f", "v", m, dimension)
        assert struct.pack("<d", table) == struct.pack("<d", pint), number  # -0.0 too


@pytest.mark.parametrize("text, dimension", [("10 mm / s ** 2", "acceleration"),
                                              ("10 mm/s**2", "acceleration"),
                                              ("3 um / s", "velocity")])
def test_the_written_forms_of_a_table_unit_are_table_units(text: str, dimension: str) -> None:
    m = _QUANTITY.fullmatch(text)
    assert m is not None
    assert _by_table(m["number"], m["unit"], dimension) == _by_pint("f", text, m, dimension)


@pytest.mark.parametrize("text, dimension", [("2 m s", "time"), ("2 u m", "length"),
                                              ("2 um", "force"), ("2 deg", "length"),
                                              ("2 micrometer", "length"), ("2 ms/s", "time")])
def test_anything_else_is_left_to_pint(text: str, dimension: str) -> None:
    """"2 m s" is a metre-second, not 2 ms; a table unit of another dimension is pint's
    error."""
    m = _QUANTITY.fullmatch(text)
    assert m is not None
    assert _by_table(m["number"], m["unit"], dimension) is None


def test_a_wrong_dimension_is_still_pints_one_line_error() -> None:
    with pytest.raises(InputError, match=r"^stage: '2 m s' is not a time, e.g. '1 s'$"):
        parse_quantity("stage", "2 m s", "time")
    assert parse_quantity("tip", "2 micrometer", "length") == 2e-6


def test_reading_and_planning_a_scene_does_not_import_pint(examples_dir) -> None:
    code = ("import sys; from microdex.io import load_scene; from microdex.planning import "
            f"plan; s = load_scene({str(examples_dir / 'paper_220um.toml')!r}); plan(s); "
            "print('pint' in sys.modules)")
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert run.returncode == 0, run.stderr
    assert run.stdout.strip() == "False"


def _outcome(text: str, dimension: str) -> str:
    try:
        return repr(parse_quantity("f", text, dimension))
    except InputError as e:
        return f"InputError: {e}"


@pytest.mark.parametrize("text, dimension", [
    ("10 mm/s* *2", "acceleration"), ("10 mm / s *\t* 2", "acceleration"),
    ("10 mm/s ** 2", "acceleration"), ("10 mm/s^ 2", "acceleration"),
    ("3 um\t/\u00a0s", "velocity"), ("10 mm/s***2", "acceleration"), ("10 mm//s", "velocity"),
    ("2 m  s", "time"),
    ("2 µ m", "length"), ("2 μm/s", "velocity"), ("2 MPa", "pressure"), ("2 mpa", "pressure")])
def test_a_table_unit_is_read_as_pint_reads_it_or_refused_as_pint_refuses_it(
        text: str, dimension: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """However it is spaced: "s* *2" is no power in our grammar (pint is never asked), so
    the table must not read it as `s^2`."""
    with_table = _outcome(text, dimension)
    monkeypatch.setattr(units, "_by_table", lambda number, unit, dimension: None)
    assert with_table == _outcome(text, dimension)
