"""Finished trials read back to resume a campaign, checked to be this campaign's own.

Trials are deterministic (design.py): trial k's sweep cell and parameter values follow from
the spec alone, so a row whose values are not those the spec draws for its trial belongs to
another campaign (another seed, distribution or sweep) or was edited. Its metrics must be
what a trial can produce (finite where a trial writes a number, none below zero where none
can be). A broken rule is one line naming where the row comes from, the column and the rule.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import pyarrow as pa

from microdex.campaign.design import drawn_values
from microdex.campaign.results import schema, values_equal
from microdex.campaign.spec import CampaignSpec
from microdex.errors import InputError, MicrodexError
from microdex.model import FINGER_COUNT

__all__ = ["ResumedRows", "checked_rows", "gathered_rows", "kept_rows", "rows_agree"]

Row = dict[str, Any]

_AT_LEAST_ZERO = ("failure_t", "pose_error_um",
                  *(f"peak_force{i + 1}_uN" for i in range(FINGER_COUNT)))


def checked_rows(table: pa.Table, spec: CampaignSpec, where: str) -> dict[int, Row]:
    """The rows of `table` by trial index, each checked to be a row `spec` can produce; a
    trial given twice is refused. InputError naming `where` (a file, or "resume")."""
    if table.num_rows > spec.total_trials:  # before its rows are made Python objects
        raise InputError(where, None, f"holds {table.num_rows} rows: more than the "
                                      f"campaign's {spec.total_trials} trials")
    rows: dict[int, Row] = {}
    for row in table.to_pylist():
        k = check_row(row, spec, where)
        if k in rows:
            raise InputError(f"{where}: trial", k, "is given twice")
        rows[k] = row
    return rows


@dataclass(frozen=True)
class _Checked:
    """`gathered_rows`'s proof of the spec and the rows (these very objects) it checked: a
    `dataclasses.replace` of a ResumedRows copies it, so it must name what it proves."""

    spec: CampaignSpec
    rows: dict[int, Row]


@dataclass(frozen=True)
class ResumedRows:
    """A resumed campaign's finished rows by trial index, each checked (`checked_rows`)
    to be a row `spec` can produce. Only `gathered_rows` makes one (`CampaignFolder.resumed`
    calls it), so `run_campaign` can take its rows as they are (checking them again cost
    0.08 s per 1000 rows)."""

    spec: CampaignSpec
    rows: dict[int, Row]
    made_by: object = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        proof = self.made_by
        if not (isinstance(proof, _Checked) and proof.spec is self.spec
                and proof.rows is self.rows):
            raise TypeError("ResumedRows are made by microdex.campaign.resumed.gathered_rows, "
                            "which checks each row")


def gathered_rows(spec: CampaignSpec, tables: Iterable[tuple[str, pa.Table]]) -> ResumedRows:
    """The rows of the named finished tables of a resume (`--resume NAME` in errors), each
    checked; a trial in two tables must have the same row in both (two runs agree)."""
    rows: dict[int, Row] = {}
    origin: dict[int, str] = {}
    for name, table in tables:
        for k, row in checked_rows(table, spec, f"--resume {name}").items():
            if k in rows and not rows_agree(rows[k], row):
                raise InputError(f"--resume {name}: trial", k,
                                 f"differs from its row in {origin[k]}: rows of two runs")
            rows[k], origin[k] = row, name
    return ResumedRows(spec, rows, _Checked(spec, rows))


def kept_rows(resume: pa.Table | ResumedRows, spec: CampaignSpec) -> list[Row]:
    """The rows a resume of `spec` keeps: those of ResumedRows checked for `spec` as they
    are; a table's checked now, its schema first."""
    if isinstance(resume, ResumedRows):
        if resume.spec != spec:
            raise InputError("resume", None, "holds rows checked for another campaign spec")
        return list(resume.rows.values())
    if not resume.schema.equals(schema(spec), check_metadata=True):
        raise InputError("resume", resume.schema.names, "is not a table of this campaign")
    return list(checked_rows(resume, spec, "resume").values())


def rows_agree(a: Row, b: Row) -> bool:
    """The same columns and values, NaN equal to NaN (a trial's row in two files)."""
    return a.keys() == b.keys() and all(values_equal(a[c], b[c]) for c in a)


def check_row(row: Row, spec: CampaignSpec, where: str) -> int:
    """Check one row (see the module's rules); its trial index."""
    k = row["trial"]
    if not isinstance(k, int) or not 0 <= k < spec.total_trials:
        raise InputError(f"{where}: trial", k, "is not a trial of this campaign "
                                               f"(0 to {spec.total_trials - 1})")
    if row["cell"] != k // spec.trials:
        raise InputError(f"{where}: cell", row["cell"],
                         f"must be {k // spec.trials}, the sweep cell of trial {k}")
    drawn = _drawn(spec, k)
    for name in spec.parameters:
        want, got = drawn.get(name, math.nan), row[name]
        if not (got == want or (math.isnan(want) and got is not None and math.isnan(got))):
            raise InputError(f"{where}: {name}", got, "is not the value this campaign draws "
                             f"for trial {k} ({want:.12g}): a row of another campaign, "
                             "or edited")
    _check_metrics(row, k, where)
    return k


def _drawn(spec: CampaignSpec, k: int) -> dict[str, float]:
    """The parameter values trial k draws; none (NaN in its row) when its draw is refused
    (the trial's row then records the error, worker.run_trial)."""
    try:
        return drawn_values(spec, k)
    except (MicrodexError, ArithmeticError, ValueError):
        return {}


def _check_metrics(row: Row, k: int, where: str) -> None:
    def refuse(column: str, rule: str) -> InputError:
        return InputError(f"{where}: {column}", row[column], f"(trial {k}) {rule}")

    success, cause = row["success"], row["cause"]
    if not isinstance(success, bool):
        raise refuse("success", "must be true or false")
    if success and cause is not None:
        raise refuse("cause", "must be empty for a success")
    if not success and not cause:
        raise refuse("cause", "must name the cause of a failure")
    for column in _AT_LEAST_ZERO:
        v = row[column]
        if v is None or not (0 <= v < math.inf or math.isnan(v)):
            raise refuse(column, "must be >= 0 or NaN")
    angle = row["angle_error_deg"]
    if angle is None or not (-180 <= angle <= 180 or math.isnan(angle)):
        raise refuse("angle_error_deg", "must lie in [-180, 180] or be NaN")
    margin = row["min_friction_margin_uN"]
    if margin is None or math.isinf(margin):
        raise refuse("min_friction_margin_uN", "must be finite or NaN")
    if row["events"] is not None and row["events"] < 0:
        raise refuse("events", "must be >= 0")
    if row["failure_finger"] not in (None, *range(1, FINGER_COUNT + 1)):
        raise refuse("failure_finger", "must be 1, 2, 3 or empty")
