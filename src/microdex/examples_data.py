"""The shipped example files (package data `microdex/examples`) and `microdex examples DIR`.

In the repository `src/microdex/examples` is a link to the top-level `examples/` folder, so
that there is one copy of each file; in a wheel the files are copied into the package.
"""

from __future__ import annotations

from importlib.resources import as_file, files
from importlib.resources.abc import Traversable
from pathlib import Path

from microdex.atomic import write_bytes_atomic
from microdex.errors import InputError

DEMO_SCENE = "paper_220um.toml"


def shipped() -> dict[str, Traversable]:
    """File name → shipped example file (TOML scenes and campaigns, notebooks), sorted
    by name."""
    folder = files("microdex") / "examples"
    return {f.name: f for f in sorted(folder.iterdir(), key=lambda f: f.name)
            if f.is_file() and not f.name.startswith((".", "_"))}


def shipped_path(name: str) -> Path:
    """The path of the shipped example `name` (a real file: the package is not zipped)."""
    found = shipped().get(name)
    if found is None:
        raise InputError("example", name, f"is not a shipped example ({', '.join(shipped())})")
    with as_file(found) as path:
        return Path(path)


def copy_examples(directory: str | Path) -> list[Path]:
    """Copy every shipped example into `directory` (made if needed); refuse, before writing
    anything, a file that is already there. Each file is written completely or not at all,
    and never over a file (one made since the check is refused too)."""
    d = Path(directory)
    if d.exists() and not d.is_dir():
        raise InputError("DIR", str(d), "is not a folder")
    if d.is_symlink() and not d.exists():  # no folder is made at the link's target
        raise InputError("DIR", str(d), f"is a link to a missing folder "
                                        f"({str(d.readlink())!r})")
    examples = shipped()
    taken = [n for n in examples if (d / n).exists() or (d / n).is_symlink()]
    if taken:
        raise InputError("DIR", str(d), f"already holds {taken[0]}: not overwritten "
                         "(choose an empty folder)")
    out = []
    for name, src in examples.items():
        try:
            out.append(write_bytes_atomic(d / name, src.read_bytes(), overwrite=False))
        except FileExistsError:
            raise InputError("DIR", str(d), f"already holds {name}: not overwritten "
                             "(choose an empty folder)") from None
    return out
