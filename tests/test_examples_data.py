"""Examples as package data: one copy, shipped in the package, usable from any folder."""

import filecmp
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from microdex.cli import app
from microdex.errors import InputError
from microdex.examples_data import shipped

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"


def _names() -> list[str]:
    """The example files: scenes and campaigns (TOML) and notebooks."""
    return sorted(p.name for pattern in ("*.toml", "*.ipynb") for p in EXAMPLES.glob(pattern))


def test_one_copy_the_package_folder_is_the_repository_folder() -> None:
    assert (ROOT / "src" / "microdex" / "examples").resolve() == EXAMPLES.resolve()
    assert sorted(shipped()) == _names()


def test_examples_copies_every_file_and_refuses_to_overwrite(tmp_path: Path) -> None:
    out = tmp_path / "mine"
    res = CliRunner().invoke(app, ["examples", str(out)])
    assert res.exit_code == 0, res.output
    names = _names()
    assert sorted(p.name for p in out.iterdir()) == names
    assert all(filecmp.cmp(out / n, EXAMPLES / n, shallow=False) for n in names)
    (out / "paper_220um.toml").write_text("# my edits\n")
    (out / "su8_400um.toml").unlink()
    again = CliRunner().invoke(app, ["examples", str(out)])
    assert again.exit_code == 2
    assert again.stderr.strip().splitlines() == [
        f"error: DIR: {str(out)!r} already holds 01_design_plan_simulate.ipynb: not overwritten "
        "(choose an empty folder)"]
    assert (out / "paper_220um.toml").read_text() == "# my edits\n"  # kept
    assert not (out / "su8_400um.toml").exists()  # nothing written after a refusal


def test_examples_into_a_file_is_refused(tmp_path: Path) -> None:
    f = tmp_path / "f"
    f.write_text("x")
    res = CliRunner().invoke(app, ["examples", str(f)])
    assert res.exit_code == 2
    assert res.stderr.strip() == f"error: DIR: {str(f)!r} is not a folder"


def test_examples_into_a_dangling_link_says_so(tmp_path: Path) -> None:
    """It said the link 'already holds 01_design_plan_simulate.ipynb': it holds nothing."""
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "missing" / "folder")
    res = CliRunner().invoke(app, ["examples", str(link)])
    assert res.exit_code == 2
    assert res.stderr.strip() == (f"error: DIR: {str(link)!r} is a link to a missing folder "
                                  f"({str(tmp_path / 'missing' / 'folder')!r})")
    assert not (tmp_path / "missing").exists()


def test_demo_from_an_empty_folder_of_a_built_package(tmp_path: Path) -> None:
    """Build the package as a wheel would hold it (setuptools build_py, from a copy of the
    sources), then run `microdex demo` from an empty folder with only that build on the path."""
    src = tmp_path / "src-copy"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    shutil.copytree(ROOT / "src", src / "src", symlinks=True,
                    ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
    shutil.copytree(EXAMPLES, src / "examples")
    build = tmp_path / "build"
    subprocess.run([sys.executable, "-c", "from setuptools import setup; setup()", "-q",
                    "build_py", "--build-lib", str(build)], cwd=src, check=True,
                   capture_output=True, timeout=300)
    packaged = build / "microdex" / "examples"
    assert not packaged.is_symlink() and (packaged / "paper_220um.toml").is_file()
    assert sorted(p.name for p in packaged.iterdir()) == _names()  # notebooks too
    empty = tmp_path / "empty"
    empty.mkdir()
    env = {**os.environ, "PYTHONPATH": str(build)}
    res = subprocess.run([sys.executable, "-c", "from microdex.cli import app; app()", "demo"],
                         cwd=empty, env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    reports = list((empty / "runs").glob("paper_220um-*/report.html"))
    assert len(reports) == 1 and reports[0].stat().st_size > 0
    assert res.stdout.rstrip().endswith(f"report: {Path('runs') / reports[0].parent.name}"
                                        "/report.html")


def test_a_file_made_after_the_check_is_not_overwritten(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch) -> None:
    """Another program writes one of the names between the check and the copy."""
    import microdex.atomic as atomic
    import microdex.examples_data as ed

    real = atomic.write_atomic
    last = sorted(shipped())[-1]

    def racing(path: Path, write: Callable[[Path], object], **kw: Any) -> Path:
        def theirs_first(tmp: Path) -> object:  # as the temporary file is written
            theirs = tmp.parent / last
            if not theirs.exists():
                theirs.write_text("# theirs\n")
            return write(tmp)
        return real(path, theirs_first, **kw)

    monkeypatch.setattr(atomic, "write_atomic", racing)
    with pytest.raises(InputError, match=f"already holds {last}: not overwritten"):
        ed.copy_examples(tmp_path / "mine")
    assert (tmp_path / "mine" / last).read_text() == "# theirs\n"
    assert not [p for p in (tmp_path / "mine").iterdir() if p.name.startswith(".")]
