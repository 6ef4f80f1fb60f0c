"""The example notebooks: stored without outputs, and every cell runs (their last cell asserts
on the outcome) in a fresh kernel, in an empty temporary folder, on this checkout's sources."""

import os
import shutil
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

ROOT = Path(__file__).resolve().parent.parent
NOTEBOOKS = sorted((ROOT / "examples").glob("*.ipynb"))


def test_there_are_the_two_notebooks() -> None:
    assert [p.name for p in NOTEBOOKS] == ["01_design_plan_simulate.ipynb",
                                           "02_calibrate_run_twin.ipynb"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_stored_without_outputs(path: Path) -> None:
    nb = nbformat.read(path, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code and all(c.outputs == [] and c.execution_count is None for c in code)
    assert code[-1].source.count("assert ") >= 5  # the checks on the outcome


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_runs_without_error(path: Path, tmp_path: Path) -> None:
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy2(path, work / path.name)
    nb = nbformat.read(work / path.name, as_version=4)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(ROOT / "src"), *filter(None, [os.environ.get("PYTHONPATH")])])}
    # a generous per-cell bound: a busy machine is slow, never wrong
    client = NotebookClient(nb, timeout=600, kernel_name="python3",
                            resources={"metadata": {"path": str(work)}})
    client.execute(env=env)  # raises CellExecutionError on the first failing cell
    assert all(o.get("output_type") != "error" for c in nb.cells if c.cell_type == "code"
               for o in c.outputs)
    if path.stem.startswith("02"):  # written in the notebook's own folder, completely
        assert (work / "calib.json").stat().st_size > 0
        assert (work / "run.jsonl").stat().st_size > 0
