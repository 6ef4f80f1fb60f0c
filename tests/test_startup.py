"""What `import microdex`, `microdex --help` and `microdex design` load (issue 15): asserted
on the modules imported in a fresh process, never on wall-clock time."""

from __future__ import annotations

import ast
import importlib
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("numpy", "scipy", "pint", "pyarrow", "pandas", "dask", "matplotlib", "fastapi",
         "cv2", "numba", "rich", "typer")


def loaded_after(code: str) -> set[str]:
    """The modules in sys.modules after running `code` in a fresh interpreter."""
    probe = code + "\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         cwd=ROOT, env=env, timeout=120, check=True).stdout
    return set(json.loads(out.splitlines()[-1]))


def cli(*args: str) -> str:
    """Run the command line in-process of a fresh interpreter: code that calls its app."""
    return ("import sys\nfrom microdex.cli import app\nsys.argv = ['microdex', "
            + ", ".join(repr(a) for a in args) + "]\ntry:\n    app()\nexcept SystemExit:\n"
            "    pass")


def tops(modules: set[str]) -> set[str]:
    return {m.split(".")[0] for m in modules}


def test_import_microdex_loads_no_heavy_package() -> None:
    mods = loaded_after("import microdex")
    assert tops(mods) & set(HEAVY) == set()
    assert {m for m in mods if m.startswith("microdex")} == {"microdex", "microdex._lazy"}


def test_names_still_resolve_on_first_use() -> None:
    import microdex
    from microdex import plan
    from microdex.planning.assemble import plan as planner

    assert plan is planner
    for name in microdex.__all__:
        assert getattr(microdex, name) is not None
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        microdex.nope  # noqa: B018


PACKAGES = sorted(".".join(p.relative_to(ROOT / "src").parent.parts)
                  for p in (ROOT / "src" / "microdex").rglob("__init__.py"))


def type_checking_imports(package: str) -> dict[str, str]:
    """Name → module of the imports under `if TYPE_CHECKING:` in `package`'s __init__ ("" for
    a submodule imported from the package itself)."""
    path = ROOT / "src" / Path(*package.split(".")) / "__init__.py"
    found: dict[str, str] = {}
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.If) and ast.unparse(node.test) == "TYPE_CHECKING":
            for imp in node.body:
                assert isinstance(imp, ast.ImportFrom) and imp.module, ast.unparse(imp)
                for alias in imp.names:
                    found[alias.asname or alias.name] = ("" if imp.module == package
                                                         else imp.module)
    return found


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_of_every_package_resolves(package: str) -> None:
    mod = importlib.import_module(package)
    names = mod.__all__
    assert len(set(names)) == len(names), package
    for name in names:
        value = getattr(mod, name)  # AttributeError if the name is listed but missing
        assert value is not None, f"{package}.{name}"


@pytest.mark.parametrize("package", [p for p in PACKAGES
                                     if hasattr(importlib.import_module(p), "_WHERE")])
def test_lazy_tables_agree(package: str) -> None:
    """The lazy map `_WHERE`, `__all__` and the imports type checkers see list the same
    names, each from the same module; the only others are defined eagerly (a global such
    as `__version__`, or a property of the package's module class)."""
    mod = importlib.import_module(package)
    where = dict(mod._WHERE)
    eager = {n for n in mod.__all__ if n not in where
             and (n in vars(mod) or isinstance(getattr(type(mod), n, None), property))}
    assert set(mod.__all__) == set(where) | eager
    typed = type_checking_imports(package)
    assert {n: m for n, m in typed.items() if n in where} == where
    assert set(typed) - set(where) <= eager


def test_design_stays_the_function_after_its_submodule_is_imported() -> None:
    mods = loaded_after("import microdex, microdex.design.rules\n"
                        "from microdex.design.report import design\n"
                        "assert microdex.design is design\n"
                        "from microdex import design as d\nassert d is design")
    assert "microdex.design.rules" in mods


def test_campaign_is_the_callable_submodule() -> None:
    mods = loaded_after("import microdex\nassert callable(microdex.campaign)\n"
                        "assert microdex.campaign.__name__ == 'microdex.campaign'")
    assert "microdex.campaign.run" not in mods  # loaded on the first call only


def test_help_loads_no_command_implementation() -> None:
    mods = loaded_after(cli("--help"))
    assert tops(mods) & {"numpy", "scipy", "pint", "pyarrow", "dask", "matplotlib",
                         "fastapi", "uvicorn", "cv2"} == set()
    assert "rich.markdown" not in mods
    assert {"microdex.planning", "microdex.sim", "microdex.campaign.run",
            "microdex.station.executor", "microdex.web.app"} & mods == set()


def test_design_loads_only_what_it_uses() -> None:
    mods = loaded_after(cli("design", "examples/paper_design.toml"))
    assert {"microdex.design.report", "microdex.io.scene_file", "microdex.viz.tables"} <= mods
    unused = {m for m in mods if m.split(".")[:2] in (["microdex", "planning"],
                                                      ["microdex", "sim"],
                                                      ["microdex", "vision"],
                                                      ["microdex", "calibration"])}
    assert unused - {"microdex.calibration"} == set()
    assert {"microdex.campaign.run", "microdex.station.executor", "microdex.web.app"} \
        & mods == set()
    assert tops(mods) & {"pyarrow", "matplotlib", "fastapi", "uvicorn", "cv2"} == set()


@pytest.mark.parametrize(("args", "code"), [(["version"], 0), (["plan", "no-such.toml"], 2)])
def test_the_script_freezes_what_is_alive_before_the_teardown(args: list[str],
                                                               code: int) -> None:
    """`microdex` (cli.main) exits with its command's code, its exit handlers run, and the
    objects alive by then are frozen, so that the interpreter's teardown does not collect
    them (0.4 s after a campaign)."""
    probe = ("import atexit, gc, sys\nfrom microdex.cli import main\n"
             "atexit.register(lambda: print('frozen', gc.get_freeze_count() > 1000))\n"
             f"sys.argv = ['microdex', *{args!r}]\nmain()")
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    got = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         cwd=ROOT, env=env, timeout=120)
    assert got.returncode == code, got.stderr
    assert got.stdout.splitlines()[-1] == "frozen True"
