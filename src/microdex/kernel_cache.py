"""numba's cache of a module's kernels kept in step with the modules those kernels call.

numba judges a cached kernel by the stamp of its own source file only, yet compiles the
kernels it calls into it: after an edit or a `git checkout` of `fast_solve.py` alone, the
kernels of `fast.py` were loaded as compiled against the old `fast_solve.py` (numba issue
1833; its documentation: "Cache invalidation fails to recognize changes in symbols defined
in a different file"). `forget_if_callees_changed` removes a module's cached kernels when a
callee's bytes differ from those they were compiled with, in each folder numba keeps them
in (`cache_folders`: the user's NUMBA_CACHE_DIR, the module's `__pycache__`, numba's
user-wide cache folder when `__pycache__` cannot be written); a folder that cannot be
written is left as it is.
"""

from __future__ import annotations

import hashlib
import os
import sys
from collections.abc import Sequence
from contextlib import suppress
from pathlib import Path

from microdex.atomic import write_text_atomic

__all__ = ["cache_folders", "cache_subpath", "forget_if_callees_changed"]


def cache_folders(module: Path) -> list[Path]:
    """The folders numba may keep the kernels of the module file `module` in, as its cache
    locators name them: `NUMBA_CACHE_DIR/SUBPATH`, `__pycache__` beside the module, then
    the user-wide `~/.cache/numba/SUBPATH` (`cache_subpath`)."""
    from numba.misc.appdirs import AppDirs

    source = os.path.abspath(module)
    chosen = _numba_cache_dir()
    folders = [Path(chosen) / cache_subpath(source)] if chosen else []
    folders.append(Path(source).parent / "__pycache__")
    folders.append(Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)
                   / cache_subpath(source))
    return folders


def _numba_cache_dir() -> str:
    """The user's NUMBA_CACHE_DIR as numba read it ("" when not set)."""
    from numba.core import config

    return str(getattr(config, "CACHE_DIR", "") or "")


def cache_subpath(source: str) -> str:
    """The folder numba names after a module's folder in a cache folder of its own
    (numba.core.caching's `get_suitable_cache_subpath`: the folder's name and the SHA-1 of
    its absolute path; tests/test_sim_kernel_cache.py compares them)."""
    folder = os.path.dirname(os.path.abspath(source))
    return f"{os.path.split(folder)[-1]}_{hashlib.sha1(folder.encode()).hexdigest()}"


def forget_if_callees_changed(module: str, callees: Sequence[str]) -> bool:
    """Remove the cached kernels of the module file `module` (`STEM.*.nbi|nbc` in each
    of its `cache_folders`) unless the modules named `callees` (imported: their kernels and
    the constants numba compiles in) hold the bytes recorded with them; record those
    bytes' digest there. A callee whose file cannot be read counts as bytes of its own (the
    kernels are forgotten once, not at every import). Whether any kernels were removed."""
    path = Path(module)
    now = _digest(callees)
    folders = cache_folders(path)
    # numba makes its folder as it saves the first kernel (after this call), Python makes
    # __pycache__ only when it writes bytecode: the kernels saved there need a record
    with suppress(OSError):
        folders[0].mkdir(parents=True, exist_ok=True)
    removed = False
    for cache in folders:
        removed |= _forget_in(cache, path.stem, now)
    return removed


def _digest(callees: Sequence[str]) -> str:
    """The digest of the names and bytes of the imported modules `callees`."""
    digest = hashlib.sha256()
    for name in sorted(callees):
        source = sys.modules[name].__file__
        if source is None:
            raise ValueError(f"callee {name!r} has no source file")
        try:
            data = Path(source).read_bytes()
        except OSError as e:  # removed, sourceless, unreadable: a state of its own
            data = f"unreadable: {type(e).__name__}".encode()
        digest.update(name.encode() + b"\0" + data + b"\0")
    return digest.hexdigest() + "\n"


def _forget_in(cache: Path, stem: str, now: str) -> bool:
    """In the folder `cache` (if it is one and can be written): remove the kernels of the
    module `stem` unless its record holds `now`, and record `now`. Whether any were
    removed."""
    if not cache.is_dir():
        return False
    record = cache / f"{stem}.callees.sha256"
    try:
        if record.read_text() == now:
            return False
    except (OSError, UnicodeDecodeError):
        pass  # no record yet: kernels cached before it are of unknown callees
    stale = [*cache.glob(f"{stem}.*.nbi"), *cache.glob(f"{stem}.*.nbc")]
    try:
        for f in stale:
            f.unlink(missing_ok=True)
        write_text_atomic(record, now)
    except OSError:  # a folder that cannot be written: numba caches elsewhere
        return False
    return bool(stale)
