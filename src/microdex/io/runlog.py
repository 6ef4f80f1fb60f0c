"""Run logs: JSON lines flushed as they are written, readable after a crash."""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import json
import os
import platform
import sys
import threading
import time
from pathlib import Path
from typing import IO, Any

import numpy as np

FORMAT = "microdex.runlog"
VERSION = 1


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    return repr(value)


def describe_calibration(calibration: Any) -> Any:
    """A JSON-friendly description of a calibration object (None: identity)."""
    if calibration is None:
        return {"type": "identity"}
    from microdex.calibration.frames import Calibration
    from microdex.io.calib_file import calibration_to_dict

    if isinstance(calibration, Calibration):
        return {"type": "Calibration", "data": calibration_to_dict(calibration)}
    for attr in ("to_dict", "as_dict"):
        fn = getattr(calibration, attr, None)
        if callable(fn):
            return {"type": type(calibration).__name__, "data": fn()}
    if dataclasses.is_dataclass(calibration) and not isinstance(calibration, type):
        return {"type": type(calibration).__name__, "data": dataclasses.asdict(calibration)}
    return {"type": type(calibration).__name__, "repr": repr(calibration)}


def versions() -> dict[str, str]:
    """Versions of microdex, Python, NumPy and the platform."""
    from microdex import __version__

    return {"microdex": __version__, "python": sys.version.split()[0],
            "numpy": np.__version__, "platform": platform.platform()}


class RunLog:
    """Append JSON records, one per line, each flushed at once (fsync for events).

    A write that fails (a full disk) raises an OSError naming the log, once: the file is
    closed and later writes are dropped, so that the records of the stop that follows
    cannot fail again on their way to it; `error` keeps that first failure.
    """

    def __init__(self, path: Path | str | None) -> None:
        self.path = Path(path) if path is not None else None
        self._file: IO[str] | None = None
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if self.path.exists() and not self.path.is_file():  # a pipe's open would wait
                raise OSError(errno.EEXIST, "not a regular file: a folder, a device or a "
                                            "pipe is never a run log", str(self.path))
            self._file = self.path.open("w", encoding="utf-8")
        self._lock = threading.Lock()
        self.records = 0
        self.error: OSError | None = None

    def write(self, record_type: str, /, *, sync: bool = False, **fields: Any) -> None:
        """Write one record {"type": record_type, "wall": unix time, **fields}."""
        if self._file is None:
            return
        record = {"type": record_type, "wall": time.time(), **fields}
        line = json.dumps(record, default=_jsonable, allow_nan=True)
        with self._lock:
            if self._file.closed:
                return
            try:
                self._file.write(line + "\n")
                self._file.flush()
                if sync:
                    os.fsync(self._file.fileno())
            except OSError as e:
                raise self._failed(e) from e
            self.records += 1

    def close(self) -> None:
        """Flush and close (an OSError naming the log if the last records cannot be)."""
        with self._lock:
            if self._file is not None and not self._file.closed:
                try:
                    self._file.flush()
                    os.fsync(self._file.fileno())
                except OSError as e:
                    raise self._failed(e) from e
                self._file.close()

    def _failed(self, error: OSError) -> OSError:
        """Close the file without flushing it again; the error, naming the log."""
        assert self._file is not None
        with contextlib.suppress(OSError):
            os.close(self._file.fileno())  # the buffered lines cannot be written either
        with contextlib.suppress(OSError, ValueError):
            self._file.close()
        self.error = OSError(error.errno, error.strerror, str(self.path))
        return self.error


def write_unstarted_fault(path: Path | str | None, station: str, phase: str,
                          message: str) -> None:
    """The log of a run that never started (`phase`: "connect", the connection to
    `station` failed; or "before the run", a signal came first): header, the fault and a
    final record (the drivers stop what they reached before raising)."""
    log = RunLog(path)
    try:
        log.write("header", format=FORMAT, version=VERSION)
        log.write("config", station=station)
        log.write("versions", versions=versions())
        log.write("event", sync=True, t=0.0, kind="fault", phase=phase, message=message)
        log.write("final", sync=True, t=0.0, status="fault", error=message, ticks=0)
    finally:
        log.close()


def read_log(path: Path | str) -> list[dict[str, Any]]:
    """Parse a run log; a truncated last line (a crash mid-write) is skipped."""
    records = []
    lines = Path(path).read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:
            if i != len(lines) - 1:
                raise
    return records
