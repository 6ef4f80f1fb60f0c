"""The tutorial's Python runs as written, and the reprs it shows are what the objects print."""

import re
from pathlib import Path

import pytest

from microdex.examples_data import copy_examples

TUTORIAL = Path(__file__).resolve().parent.parent / "docs" / "tutorial.md"
SHOWN = re.compile(r"^(\w+)\s+# (.*)$")  # `name   # what it prints`


def test_tutorial_python_runs_and_shows_true_reprs(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    copy_examples(tmp_path / "my-scenes")
    monkeypatch.chdir(tmp_path)
    blocks = re.findall(r"```python\n(.*?)```", TUTORIAL.read_text(encoding="utf-8"), re.S)
    assert len(blocks) >= 5
    ns: dict[str, object] = {}
    checked = 0
    for block in blocks:
        exec(compile(block, str(TUTORIAL), "exec"), ns)  # the reader's own steps
        for line in block.splitlines():
            m = SHOWN.match(line)
            if m:
                prefix = m.group(2).split("...")[0].rstrip("; ,")
                assert repr(ns[m.group(1)]).startswith(prefix), (line, repr(ns[m.group(1)]))
                checked += 1
    assert checked == 3  # scene, plan and the campaign result
    assert (tmp_path / "plan.json").is_file()
