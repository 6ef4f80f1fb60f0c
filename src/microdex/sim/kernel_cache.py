"""numba's cache of a module's kernels kept in step with the modules those kernels call.

numba judges a cached kernel by the stamp of its own source file only, yet compiles the
kernels it calls into it: after an edit or a `git checkout` of `fast_solve.py` alone, the
kernels of `fast.py` were loaded as compiled against the old `fast_solve.py` (numba issue
1833; its documentation: "Cache invalidation fails to recognize changes in symbols defined
in a different file"). `forget_if_callees_changed` removes a module's cached kernels from
its `__pycache__` when a callee's bytes differ from those they were compiled with. Where
`__pycache__` cannot be written numba keeps its cache elsewhere (an installed package's
files do not change in place); nothing is done there.
"""

from __future__ import annotations

import hashlib
import sys
from collections.abc import Sequence
from pathlib import Path

from microdex.atomic import write_text_atomic

__all__ = ["forget_if_callees_changed"]


def forget_if_callees_changed(module: str, callees: Sequence[str]) -> bool:
    """Remove the cached kernels of the module file `module` (`__pycache__/STEM.*.nbi|nbc`)
    unless the modules named `callees` (imported: their kernels and the constants numba
    compiles in) hold the bytes recorded with them; record those bytes' digest. Whether
    any kernels were removed."""
    path = Path(module)
    cache = path.parent / "__pycache__"
    record = cache / f"{path.stem}.callees.sha256"
    digest = hashlib.sha256()
    for name in sorted(callees):
        source = sys.modules[name].__file__
        if source is None:
            raise ValueError(f"callee {name!r} has no source file")
        digest.update(name.encode() + b"\0" + Path(source).read_bytes() + b"\0")
    now = digest.hexdigest() + "\n"
    try:
        if record.read_text() == now:
            return False
    except (OSError, UnicodeDecodeError):
        pass  # no record yet: kernels cached before it are of unknown callees
    stale = [*cache.glob(f"{path.stem}.*.nbi"), *cache.glob(f"{path.stem}.*.nbc")]
    try:
        for f in stale:
            f.unlink(missing_ok=True)
        write_text_atomic(record, now)
    except OSError:  # a folder that cannot be written: numba caches elsewhere
        return False
    return bool(stale)
