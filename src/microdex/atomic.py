"""Files written completely or not at all: a temporary file beside the target, then rename.

A leaf module (it imports nothing of microdex) so that every layer can use it.
"""

from __future__ import annotations

import errno
import json
import os
import stat
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any, BinaryIO

__all__ = ["write_atomic", "write_bytes_atomic", "write_file_atomic", "write_json_atomic",
           "write_text_atomic"]


def write_atomic(path: str | Path, write: Callable[[Path], object], *,
                 overwrite: bool = True) -> Path:
    """Call `write(tmp)` on a temporary file beside `path`, then move it into place; with
    `overwrite` False it is linked into place, so an existing `path` (FileExistsError) is
    never replaced, even one made a moment before.

    The folder is created if needed; the file gets mode 0644; on any error the temporary
    file is removed and the target is left as it was. An OSError names the target (not the
    temporary file), so that the user is told which output could not be written. A
    symbolic link is written through (the file it names is replaced, the link stays); a
    target that is there and no regular file (a device, a pipe, a folder) is refused.
    """
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)  # its error names the folder
    real = _regular_target(p)
    try:
        # same suffix as the target: writers that infer the format from it keep working
        fd, tmp = tempfile.mkstemp(prefix=f".{p.stem}.", suffix=p.suffix, dir=real.parent)
    except OSError as e:
        raise _naming(e, p) from e
    os.close(fd)
    try:
        write(Path(tmp))
        os.chmod(tmp, 0o644)
        if overwrite:
            os.replace(tmp, real)
        else:
            os.link(tmp, real)
            os.unlink(tmp)
    except BaseException as e:
        Path(tmp).unlink(missing_ok=True)
        if isinstance(e, OSError):
            raise _naming(e, p) from e
        raise
    return p


def _regular_target(path: Path) -> Path:
    """The file that writing `path` replaces: the path, or the file its links lead to;
    an OSError naming `path` if that is there and no regular file."""
    real = Path(os.path.realpath(path))
    try:
        mode = real.stat().st_mode
    except FileNotFoundError:
        return real
    if stat.S_ISDIR(mode):
        raise IsADirectoryError(errno.EISDIR, os.strerror(errno.EISDIR), str(path))
    if not stat.S_ISREG(mode):
        raise OSError(errno.EEXIST, "not a regular file: a device, a pipe or a socket is "
                                    "never replaced", str(path))
    return real


def _naming(error: OSError, target: Path) -> OSError:
    """The same kind of OSError, naming the target file."""
    return type(error)(error.errno, error.strerror, str(target))


def write_file_atomic(path: str | Path, write: Callable[[BinaryIO], object]) -> Path:
    """`write_atomic` for writers of an open binary file (Parquet's): the file is opened
    here, so that a name of bytes that are not UTF-8 is written (pyarrow, given the name,
    could not encode it)."""
    def to_file(tmp: Path) -> None:
        with open(tmp, "wb") as f:
            write(f)

    return write_atomic(path, to_file)


def write_bytes_atomic(path: str | Path, data: bytes, *, overwrite: bool = True) -> Path:
    """Write bytes atomically (`overwrite` as in `write_atomic`)."""
    return write_atomic(path, lambda p: p.write_bytes(data), overwrite=overwrite)


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write UTF-8 text atomically."""
    return write_atomic(path, lambda p: p.write_text(text, encoding="utf-8"))


def write_json_atomic(path: str | Path, data: Any, **dump: Any) -> Path:
    """Write JSON atomically (NaN refused: it is not JSON)."""
    return write_text_atomic(path, json.dumps(data, ensure_ascii=False, allow_nan=False,
                                              **dump))
