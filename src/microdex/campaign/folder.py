"""A campaign's output folder: locked while a campaign uses it; the finished trials written as
they arrive, so that a killed campaign loses only the trials in flight and `--resume` picks
the others up; the final files written at the end.

    DIR/.campaign.lock            flock()ed by the campaign using DIR (the OS releases it)
    DIR/campaign.json             the spec, written when the campaign starts
    DIR/parts/part-NNNNNN.parquet finished trials, one file per finished chunk (+ wall time)
    DIR/results.parquet, summary.json, *.png, campaign.html   the final files

Every file is written atomically; once the final table is written, the parts are removed.
"""

from __future__ import annotations

import fcntl
import json
import math
import os
from pathlib import Path
from types import TracebackType
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from microdex.atomic import write_atomic, write_json_atomic
from microdex.campaign.results import (
    FORMAT,
    RESULTS,
    SUMMARY,
    VERSION,
    CampaignResult,
    rows_to_table,
    schema,
)
from microdex.campaign.spec import CampaignSpec
from microdex.campaign.worker import WALL, Row
from microdex.errors import InputError
from microdex.io.text_input import read_json

__all__ = ["LOCK", "MANIFEST", "PARTS", "CampaignFolder"]

LOCK = ".campaign.lock"
MANIFEST = "campaign.json"
PARTS = "parts"
_TEMPORARIES = (".results.*.parquet", ".summary.*.json", ".campaign.*.json",
                ".campaign.*.html", ".success_*.png", f"{PARTS}/.part-*.parquet")


class CampaignFolder:
    """The output folder of one running campaign (a context manager: `close` unlocks it)."""

    def __init__(self, path: Path, spec: CampaignSpec, lock_fd: int,
                 previous: pa.Table | None, next_part: int) -> None:
        self.path, self.spec, self.previous = path, spec, previous
        self._fd, self._next = lock_fd, next_part

    @classmethod
    def open(cls, path: str | Path, spec: CampaignSpec, *, resume: bool = False,
             scene: str = "") -> CampaignFolder:
        """Create and lock `path` for a campaign of `spec`. Without `resume` it must not hold
        finished trials already; with it, they are read (`previous`) and must be of `spec`.
        Refused (InputError): an unwritable folder, one in use by another campaign."""
        d = Path(path)
        if resume and not d.is_dir():
            raise InputError("--resume", str(d), "holds no campaign to resume")
        try:
            d.mkdir(parents=True, exist_ok=True)
            fd = os.open(d / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise InputError("-o", str(d), f"is not a writable folder ({e.strerror})") from None
        try:
            _lock(fd, d)
            previous = _previous(d, spec) if resume else None
            if not resume:
                _refuse_earlier(d)
            for pattern in _TEMPORARIES:  # left by a campaign killed while writing
                for p in d.glob(pattern):
                    p.unlink(missing_ok=True)
            (d / PARTS).mkdir(exist_ok=True)
            write_json_atomic(d / MANIFEST, {"format": FORMAT, "version": VERSION,
                                             "scene": scene, "spec": spec.to_dict()},
                              indent=2)
            nxt = 1 + max((_part_number(p) for p in (d / PARTS).glob("part-*.parquet")),
                          default=0)
        except OSError as e:
            os.close(fd)
            raise InputError("-o", str(d), f"is not a writable folder ({e.strerror})") from None
        except BaseException:
            os.close(fd)
            raise
        return cls(d, spec, fd, previous, nxt)

    def append(self, rows: list[Row]) -> None:
        """Write finished rows (with their `WALL` time) as a new part, atomically."""
        ordered = sorted(rows, key=lambda r: int(r["trial"]))
        table = rows_to_table(ordered, self.spec).append_column(
            WALL, pa.array([float(r.get(WALL, math.nan)) for r in ordered], pa.float64()))
        name = self.path / PARTS / f"part-{self._next:06d}.parquet"
        try:
            write_atomic(name, lambda p: pq.write_table(table, p))
        except OSError as e:
            raise InputError("-o", str(self.path), f"cannot be written ({e.strerror}); the "
                             "trials written so far are kept (--resume)") from None
        self._next += 1

    def finish(self, result: CampaignResult, figures: bool = True) -> Path:
        """Write the final files (`result.save`), then remove the parts (all in the table)."""
        result.save(self.path, figures=figures)
        for p in (self.path / PARTS).glob("part-*.parquet"):
            p.unlink()
        if not any((self.path / PARTS).iterdir()):
            (self.path / PARTS).rmdir()
        return self.path

    def close(self) -> None:
        """Unlock the folder."""
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> CampaignFolder:
        return self

    def __exit__(self, kind: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def _lock(fd: int, d: Path) -> None:
    """Take the folder's lock (or refuse, naming the holder's pid); write our pid in it."""
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        holder = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
        raise InputError("-o", str(d), f"is in use by another campaign (pid {holder})") from None
    os.ftruncate(fd, 0)
    os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)


def _part_number(p: Path) -> int:
    try:
        return int(p.stem.removeprefix("part-"))
    except ValueError:
        return 0


def _finished_files(d: Path) -> list[Path]:
    """The files holding finished trials: the final table, then the parts."""
    final = [d / RESULTS] if (d / RESULTS).exists() else []
    return final + sorted((d / PARTS).glob("part-*.parquet"))


def _refuse_earlier(d: Path) -> None:
    """Without --resume, a folder that holds an earlier campaign's trials is not reused."""
    if _finished_files(d) or (d / SUMMARY).exists():
        raise InputError("-o", str(d), "already holds a campaign: continue it with --resume, "
                         "or choose another folder")


def _previous(d: Path, spec: CampaignSpec) -> pa.Table:
    """The finished trials in `d` (final table and parts), checked to be of `spec`."""
    stored = _stored_spec(d)
    if stored is None:
        raise InputError("--resume", str(d), "holds no campaign to resume")
    if stored != json.loads(json.dumps(spec.to_dict())):
        raise InputError("--resume", str(d), "holds a campaign with another spec")
    want = schema(spec)
    rows: dict[int, Row] = {}
    for f in _finished_files(d):
        try:
            t = pq.read_table(f)
        except (OSError, ValueError) as e:
            raise InputError("--resume", str(f), f"cannot be read ({e})") from None
        if WALL in t.column_names:
            t = t.drop_columns([WALL])
        if not t.schema.equals(want, check_metadata=True):
            raise InputError("--resume", str(f), "is not a table of this campaign")
        rows.update((int(r["trial"]), r) for r in t.to_pylist())
    return rows_to_table(list(rows.values()), spec)


def _stored_spec(d: Path) -> Any:
    """The spec recorded in the folder (campaign.json, else an older summary.json); a
    pipe or device there is refused, never read (a folder someone else wrote)."""
    for name in (MANIFEST, SUMMARY):
        path = d / name
        if not os.path.lexists(path):
            continue
        if not path.is_file():
            raise InputError("--resume", str(path), "is not a regular file")
        try:
            return read_json(path)["spec"]
        except (InputError, OSError, ValueError, KeyError, TypeError, RecursionError):
            raise InputError("--resume", str(path), "cannot be read") from None
    return None
