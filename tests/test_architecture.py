"""The structure of docs/architecture.md: the import contracts (`lint-imports`) hold, and
the core packages do no file I/O (every file format lives in microdex.io)."""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / "src" / "microdex"
CORE = ("model", "mechanics", "design", "planning", "sim")
FILE_FUNCTIONS = {"open", "write_atomic", "write_json_atomic", "write_text_atomic"}
FILE_METHODS = {"open", "read_text", "read_bytes", "write_text", "write_bytes", "mkdir",
                "unlink", "savez", "savetxt", "loadtxt", "dump", "load", "fromfile",
                "tofile", "write_table", "read_table"}
FILE_MODULES = {"os", "shutil", "tempfile"}  # os.replace, shutil.copy, tempfile.mkstemp...


def file_calls(source: str) -> list[str]:
    """The calls in `source` that open, read, write or move files: `open(...)`, the
    atomic writers, and methods such as `Path.write_text`, `np.load`, `json.dump`."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Name) and f.id in FILE_FUNCTIONS:
            found.append(f"{f.id}() line {node.lineno}")
        elif isinstance(f, ast.Attribute) and f.attr in FILE_METHODS:
            found.append(f".{f.attr}() line {node.lineno}")
        elif (isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name)
              and f.value.id in FILE_MODULES):
            found.append(f"{f.value.id}.{f.attr}() line {node.lineno}")
    return found


def test_the_checker_finds_file_io() -> None:
    code = ("from pathlib import Path\nimport json, numpy as np\n"
            "open('a')\nPath('b').write_text('x')\nnp.load('c')\n"
            "json.dump({}, f)\nwrite_json_atomic('d', {})\nos.replace('e', 'f')\n"
            "x = min(1, 2)\n'a'.replace('a', 'b')\n")
    assert [c.split()[0] for c in file_calls(code)] == [
        "open()", ".write_text()", ".load()", ".dump()", "write_json_atomic()",
        "os.replace()"]


@pytest.mark.parametrize("package", CORE)
def test_no_file_io_in_the_core(package: str) -> None:
    files = sorted((SRC / package).rglob("*.py"))
    assert files
    found = {str(p.relative_to(SRC)): calls for p in files
             if (calls := file_calls(p.read_text(encoding="utf-8")))}
    assert found == {}


def test_import_contracts_hold() -> None:
    exe = Path(sys.executable).parent / "lint-imports"
    cmd = [str(exe)] if exe.exists() else [shutil.which("lint-imports") or "lint-imports"]
    res = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300,
                         env={"PYTHONPATH": str(SRC.parent), "PATH": "/usr/bin:/bin"})
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-2000:]
    assert "Contracts: 3 kept, 0 broken." in res.stdout
