"""The documentation site: builds with --strict, covers the public API, maps (1)-(20)."""

import ast
import importlib
import inspect
import pkgutil
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import microdex

ROOT = Path(__file__).resolve().parent.parent
CITE = re.compile(r"\((\d{1,2})[a-z]?\)")  # "(13)", "(13a)"; "(18)–(19)" cites both


def _modules() -> list[str]:
    """Every public module of microdex (no segment starting with an underscore)."""
    found = ["microdex"] + [m.name for m in pkgutil.walk_packages(microdex.__path__,
                                                                  "microdex.")]
    return sorted(n for n in found if not any(p.startswith("_") for p in n.split(".")))


def _resolve(dotted: str) -> Any:
    """The object a dotted path names: the longest importable module, then attributes."""
    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            obj = getattr(obj, attr)
        return obj
    raise ModuleNotFoundError(dotted)


def test_equation_map_covers_1_to_20_and_names_functions_that_cite_them() -> None:
    rows = re.findall(r"^\| \((\d+)\) \|[^|]*\|(.*)\|$",
                      (ROOT / "docs" / "equations.md").read_text(encoding="utf-8"), re.M)
    assert sorted(int(n) for n, _ in rows) == list(range(1, 21))
    for n, cell in rows:
        refs = re.findall(r"\[`(microdex\.[\w.]+)`\]\[\]", cell)
        assert refs, f"({n}) names no function"
        for ref in refs:
            doc = inspect.getdoc(_resolve(ref)) or ""
            assert int(n) in {int(k) for k in CITE.findall(doc)}, f"{ref} does not cite ({n})"


def test_site_builds_strict_and_its_reference_covers_every_public_name(tmp_path: Path) -> None:
    site = tmp_path / "site"
    res = subprocess.run([sys.executable, "-m", "mkdocs", "build", "--strict", "-q",
                          "-f", str(ROOT / "mkdocs.yml"), "-d", str(site)],
                         cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert res.returncode == 0, res.stderr[-3000:]
    ids = set()
    for page in (site / "api").rglob("*.html"):
        ids.update(re.findall(r'id="(microdex[\w.]*)"', page.read_text(encoding="utf-8")))
    missing = []
    for name in _modules():
        module = importlib.import_module(name)
        if name not in ids:
            missing.append(name)
        for public in getattr(module, "__all__", []):
            if public.startswith("__"):
                continue
            obj = getattr(module, public)
            defined = f"{getattr(obj, '__module__', '')}.{getattr(obj, '__qualname__', '')}"
            if inspect.ismodule(obj):
                defined = obj.__name__
            if f"{name}.{public}" not in ids and defined not in ids:
                missing.append(f"{name}.{public}")
        tree = ast.parse(Path(inspect.getfile(module)).read_text(encoding="utf-8"))
        for node in tree.body:
            if (isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)
                    and not node.name.startswith("_") and f"{name}.{node.name}" not in ids):
                missing.append(f"{name}.{node.name}")
    assert not missing, (f"not in the API reference: {missing[:20]} ({len(missing)}); a new "
                         "top-level package or module needs a page in docs/api/ and mkdocs.yml")
