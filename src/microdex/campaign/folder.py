"""A campaign's output folder: locked while a campaign uses it; the finished trials written as
they arrive, so that a killed campaign loses only the trials in flight and `--resume` picks
the others up; the final files written at the end.

    DIR/.campaign.lock            flock()ed by the campaign using DIR (the OS releases it)
    DIR/campaign.json             the spec and the scene, written when the campaign starts
    DIR/parts/part-NNNNNN.parquet finished trials, one file per finished chunk (+ wall time),
                                  its metadata naming the campaign (spec and scene digests)
    DIR/results.parquet, summary.json, *.png, campaign.html   the final files

Every file is written atomically; once the final table is written, the parts are removed.
A resume reads back only this campaign's trials (resumed.py checks every row).
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import math
import os
from functools import cached_property
from pathlib import Path
from types import TracebackType
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from microdex.atomic import write_file_atomic, write_json_atomic
from microdex.campaign import report_process
from microdex.campaign.results import (
    FORMAT,
    RESULTS,
    SUMMARY,
    VERSION,
    CampaignResult,
    rows_to_table,
    schema,
)
from microdex.campaign.resumed import ResumedRows, gathered_rows
from microdex.campaign.spec import CampaignSpec
from microdex.campaign.worker import WALL, Row
from microdex.errors import InputError, shown
from microdex.io.text_input import path_text, read_json
from microdex.model import Scene

__all__ = ["LOCK", "MANIFEST", "PARTS", "CampaignFolder"]

LOCK = ".campaign.lock"
MANIFEST = "campaign.json"
PARTS = "parts"
_TEMPORARIES = (".results.*.parquet", ".summary.*.json", ".campaign.*.json",
                *report_process.TEMPORARIES, f"{PARTS}/.part-*.parquet")


class CampaignFolder:
    """The output folder of one running campaign (a context manager: `close` unlocks it)."""

    def __init__(self, path: Path, spec: CampaignSpec, lock_fd: int,
                 previous: ResumedRows | None, next_part: int, identity: dict[str, str],
                 cut_short: list[Path]) -> None:
        self.path, self.spec = path, spec
        self.resumed = previous  # the finished rows, checked: run_campaign's `resume`
        self.cut_short = cut_short  # finished files found cut short: their trials run again
        self._fd, self._next, self._identity = lock_fd, next_part, identity

    @cached_property
    def previous(self) -> pa.Table | None:
        """The finished rows (`resumed`) as a table, made when first asked for (`campaign
        --resume` passes `resumed` and never needs it)."""
        if self.resumed is None:
            return None
        return rows_to_table(list(self.resumed.rows.values()), self.spec)

    @classmethod
    def open(cls, path: str | Path, spec: CampaignSpec, *, resume: bool = False,
             scene: str = "", nominal: Scene | None = None) -> CampaignFolder:
        """Create and lock `path` for a campaign of `spec` on the `nominal` scene (its file
        name `scene`). Without `resume` it must not hold finished trials already; with it,
        they are read (`resumed`, for run_campaign; `previous`, their table) and must be
        this campaign's: the spec, the scene (when both runs name it) and every row are
        checked, once (resumed.py). A finished file that is
        no Parquet file (cut short by a crash of the machine) is set aside (`cut_short`):
        its trials run again. Refused (InputError): an unwritable folder, one in use by
        another campaign, another campaign's trials."""
        d = Path(path)
        identity = _identity(spec, nominal)
        if resume and not d.is_dir():
            raise InputError("--resume", str(d), "holds no campaign to resume")
        try:
            d.mkdir(parents=True, exist_ok=True)
            fd = os.open(d / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise InputError("-o", str(d), f"is not a writable folder ({e.strerror})") from None
        try:
            _lock(fd, d)
            previous, cut = _previous(d, spec, identity, scene) if resume else (None, [])
            if not resume:
                _refuse_earlier(d)
            for pattern in _TEMPORARIES:  # left by a campaign killed while writing
                for p in d.glob(pattern):
                    p.unlink(missing_ok=True)
            (d / PARTS).mkdir(exist_ok=True)
            write_json_atomic(d / MANIFEST, {"format": FORMAT, "version": VERSION,
                                             "scene": path_text(scene), "spec": spec.to_dict(),
                                             **_scene_key(identity)}, indent=2)
            nxt = 1 + max((_part_number(p) for p in (d / PARTS).glob("part-*.parquet")),
                          default=0)
        except OSError as e:
            os.close(fd)
            raise InputError("-o", str(d), f"is not a writable folder ({e.strerror})") from None
        except BaseException:
            os.close(fd)
            raise
        return cls(d, spec, fd, previous, nxt, identity, cut)

    def append(self, rows: list[Row]) -> None:
        """Write finished rows (with their `WALL` time) as a new part, atomically."""
        ordered = sorted(rows, key=lambda r: int(r["trial"]))
        table = rows_to_table(ordered, self.spec).append_column(
            WALL, pa.array([float(r.get(WALL, math.nan)) for r in ordered], pa.float64()))
        table = table.replace_schema_metadata({**(table.schema.metadata or {}),
                                               **_part_metadata(self._identity)})
        name = self.path / PARTS / f"part-{self._next:06d}.parquet"
        try:
            write_file_atomic(name, lambda f: pq.write_table(table, f))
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


def _identity(spec: CampaignSpec, nominal: Scene | None) -> dict[str, str]:
    """Digests naming the campaign: of its spec, and of its nominal scene when known."""
    out = {"spec_sha256": _digest(spec.to_dict())}
    if nominal is not None:
        from microdex.io import scene_to_dict

        out["scene_sha256"] = _digest(scene_to_dict(nominal))
    return out


def _digest(data: Any) -> str:
    text = json.dumps(data, sort_keys=True, ensure_ascii=False, allow_nan=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _scene_key(identity: dict[str, str]) -> dict[str, str]:
    return {k: v for k, v in identity.items() if k == "scene_sha256"}


_PART_KEY = b"microdex.campaign"  # a part's schema metadata: the campaign's identity


def _part_metadata(identity: dict[str, str]) -> dict[bytes, bytes]:
    return {_PART_KEY: json.dumps(identity, sort_keys=True).encode()}


def _previous(d: Path, spec: CampaignSpec, identity: dict[str, str],
              scene: str) -> tuple[ResumedRows, list[Path]]:
    """The finished trials in `d` (final table and parts), checked to be this campaign's
    (`identity`), and the finished files set aside as cut short."""
    stored = _stored_manifest(d)
    if stored is None:
        raise InputError("--resume", str(d), "holds no campaign to resume")
    ours = json.loads(json.dumps(spec.to_dict()))
    if stored.get("spec") != ours:
        raise InputError("--resume", str(d), "holds a campaign with another spec: "
                         f"{_difference(stored.get('spec'), ours)} (resume with the same spec)")
    _check_scene(d, stored, identity, scene)
    want = schema(spec)
    tables: list[tuple[str, pa.Table]] = []
    cut: list[Path] = []
    for f in _finished_files(d):
        t = _read_finished(f, identity, want)
        if t is None:
            cut.append(f)
        else:
            tables.append((path_text(f), t))
    return gathered_rows(spec, tables), cut


def _difference(theirs: Any, ours: dict[str, Any]) -> str:
    """The first key of the spec that differs, as "KEY V there, W here" (values shortened)."""
    if not isinstance(theirs, dict):
        return "it records no spec table"
    for key in ours:
        if theirs.get(key) != ours[key]:
            return f"{key} {shown(theirs.get(key))} there, {shown(ours[key])} here"
    return f"{next(k for k in theirs if k not in ours)} there"


def _check_scene(d: Path, stored: dict[str, Any], identity: dict[str, str],
                 scene: str) -> None:
    """The scene of the stored campaign must be this one: by digest, or by file name for a
    folder written before the digest was recorded."""
    theirs, ours = stored.get("scene_sha256"), identity.get("scene_sha256")
    if theirs is not None and ours is not None and theirs != ours:
        raise InputError("--resume", str(d / MANIFEST), "holds a campaign of another scene "
                         f"(or of {stored.get('scene')!r} since edited): its trials would "
                         "be mixed with this scene's")
    if theirs is None and stored.get("scene") and scene and stored["scene"] != path_text(scene):
        raise InputError("--resume", str(d / MANIFEST), "holds a campaign of another scene "
                         f"({stored['scene']!r})")


def _read_finished(f: Path, identity: dict[str, str], want: pa.Schema) -> pa.Table | None:
    """A finished file's table (without the wall time), checked to be of this campaign; None
    when it is no Parquet file (cut short)."""
    if not f.is_file():
        raise InputError("--resume", str(f), "is not a regular file")
    try:
        t = pq.read_table(f)
    except pa.ArrowInvalid:
        return None
    except (OSError, ValueError) as e:
        raise InputError("--resume", str(f), f"cannot be read ({e})") from None
    meta = dict(t.schema.metadata or {})
    theirs = _stored_identity(meta.pop(_PART_KEY, b"{}"))
    if theirs is None or any(theirs.get(k, v) != v for k, v in identity.items()):
        raise InputError("--resume", str(f), "holds trials of another campaign (another "
                         "scene, spec or seed)")
    t = t.replace_schema_metadata(meta)
    if WALL in t.column_names:
        t = t.drop_columns([WALL])
    if not t.schema.equals(want, check_metadata=True):
        raise InputError("--resume", str(f), "is not a table of this campaign")
    return t


def _stored_identity(raw: bytes) -> dict[str, Any] | None:
    """The campaign identity a finished table records (JSON), None if it is no JSON object
    (a table someone else wrote)."""
    try:
        theirs = json.loads(raw)
    except (ValueError, RecursionError):  # not JSON, or not UTF-8
        return None
    return theirs if isinstance(theirs, dict) else None


def _stored_manifest(d: Path) -> dict[str, Any] | None:
    """What the folder records of its campaign (campaign.json, else an older summary.json):
    its spec and scene; a pipe or device there is refused, never read (a folder someone
    else wrote)."""
    for name in (MANIFEST, SUMMARY):
        path = d / name
        if not os.path.lexists(path):
            continue
        if not path.is_file():
            raise InputError("--resume", str(path), "is not a regular file")
        try:
            data = read_json(path)
        except (InputError, OSError, ValueError, RecursionError):
            raise InputError("--resume", str(path), "cannot be read") from None
        if not isinstance(data, dict) or "spec" not in data:
            raise InputError("--resume", str(path), "cannot be read (it records no spec)")
        return data
    return None
