"""numba's cache of the simulator's kernels follows the modules they import from
(kernel_cache.py): numba itself judges a kernel by its own file only."""

from __future__ import annotations

import ast
import os
import subprocess
import sys
import textwrap
import types
from pathlib import Path

import pytest

import microdex
from microdex.kernel_cache import forget_if_callees_changed

SRC = Path(microdex.__file__).parent.parent


def _kernel_modules() -> list[str]:
    """The modules of microdex that compile kernels (an `@njit` in their source)."""
    package = SRC / "microdex"
    return sorted(".".join(p.relative_to(SRC).with_suffix("").parts)
                  for p in package.rglob("*.py") if "@njit" in p.read_text())


def test_the_kernel_modules_are_found() -> None:
    assert {"microdex.sim.fast", "microdex.sim.fast_solve", "microdex.planning.fast_timing",
            "microdex.mechanics.fast_supports"} <= set(_kernel_modules())


@pytest.mark.parametrize("name", _kernel_modules())
def test_a_kernel_module_names_every_module_it_imports_from(name: str) -> None:
    """A module left out of IMPORTED could change its kernels or constants under a cached
    kernel; a kernel module that imports from microdex must check its record at import."""
    import importlib

    module = importlib.import_module(name)
    tree = ast.parse(Path(module.__file__).read_text())
    imported = {node.module for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("microdex")}
    if not imported:
        return  # its kernels call none of another module
    assert imported <= set(module.IMPORTED), imported - set(module.IMPORTED)
    calls = {node.func.id for node in ast.walk(tree)
             if isinstance(node, ast.Call) and isinstance(node.func, ast.Name)}
    assert "forget_if_callees_changed" in calls


@pytest.fixture(autouse=True)
def _no_user_cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The tests in this process look for kernels in tmp_path only, not in the user's
    NUMBA_CACHE_DIR or ~/.cache/numba (subprocesses are given their own environment)."""
    from numba.core import config

    monkeypatch.setattr(config, "CACHE_DIR", "", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "user-cache"))


def _files(cache: Path) -> list[str]:
    return sorted(p.name for p in cache.iterdir())


def test_kernels_are_forgotten_when_and_only_when_a_callee_changes(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    module, callee = tmp_path / "kernels.py", tmp_path / "consts.py"
    module.write_text("")
    callee.write_text("LIMIT = 1\n")
    monkeypatch.setitem(sys.modules, "consts", types.SimpleNamespace(__file__=str(callee)))
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    cached = ["kernels.step-12.py311.nbi", "kernels.step-12.py311.1.nbc"]
    others = ["kernels_more.step-3.py311.nbi", "kernels.cpython-311.pyc"]

    def cache_them() -> None:
        for name in cached + others:
            (cache / name).write_bytes(b"x")

    cache_them()
    assert forget_if_callees_changed(str(module), ["consts"])  # no record: unknown callees
    assert _files(cache) == sorted([*others, "kernels.callees.sha256"])
    cache_them()
    assert not forget_if_callees_changed(str(module), ["consts"])
    assert _files(cache) == sorted([*cached, *others, "kernels.callees.sha256"])
    callee.write_text("LIMIT = 2\n")  # same size: only the bytes tell
    assert forget_if_callees_changed(str(module), ["consts"])
    assert _files(cache) == sorted([*others, "kernels.callees.sha256"])


def test_a_folder_that_cannot_be_written_is_left_alone(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    module, callee = tmp_path / "kernels.py", tmp_path / "consts.py"
    module.write_text("")
    callee.write_text("LIMIT = 1\n")
    (tmp_path / "__pycache__").write_text("a file where the folder would be")
    monkeypatch.setitem(sys.modules, "consts", types.SimpleNamespace(__file__=str(callee)))
    assert not forget_if_callees_changed(str(module), ["consts"])


@pytest.mark.parametrize("where", ["__pycache__", "NUMBA_CACHE_DIR", "user-wide"])
def test_a_kernel_runs_its_callees_new_code_after_an_edit_of_theirs_alone(
        tmp_path: Path, where: str) -> None:
    """What numba alone gets wrong (its issue 1833): `outer` calls `inner` of another file,
    and after an edit of that file alone it still returned the old value; also where numba
    keeps the kernels elsewhere than `__pycache__`: the user's NUMBA_CACHE_DIR, or its
    user-wide folder when `__pycache__` cannot be made."""
    (tmp_path / "inner_mod.py").write_text(textwrap.dedent("""
        from numba import njit
        @njit(cache=True)
        def inner():
            return 1
        """))
    (tmp_path / "outer_mod.py").write_text(textwrap.dedent("""
        from numba import njit
        from microdex.kernel_cache import forget_if_callees_changed
        from inner_mod import inner
        forget_if_callees_changed(__file__, ["inner_mod"])
        @njit(cache=True)
        def outer():
            return inner() + 10
        """))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), str(SRC)])}
    env.pop("NUMBA_CACHE_DIR", None)
    env["XDG_CACHE_HOME"] = str(tmp_path / "user-cache")
    kernels = {"__pycache__": tmp_path / "__pycache__", "NUMBA_CACHE_DIR": tmp_path / "nc",
               "user-wide": tmp_path / "user-cache" / "numba"}[where]
    if where == "NUMBA_CACHE_DIR":
        env["NUMBA_CACHE_DIR"] = str(kernels)
    elif where == "user-wide":
        (tmp_path / "__pycache__").write_text("a file where the folder would be")

    def outer() -> str:
        run = subprocess.run([sys.executable, "-c", "import outer_mod; print(outer_mod.outer())"],
                             cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
        assert run.returncode == 0, run.stderr
        return run.stdout.strip()

    assert outer() == "11"
    assert outer() == "11"  # from the cache
    assert list(kernels.rglob("outer_mod.*.nbi"))
    source = (tmp_path / "inner_mod.py").read_text()
    (tmp_path / "inner_mod.py").write_text(source.replace("return 1", "return 7"))
    assert outer() == "17"


def test_the_folders_are_named_as_numba_names_them(tmp_path: Path) -> None:
    from numba.core.caching import _CacheLocator

    from microdex.kernel_cache import cache_subpath

    for source in (tmp_path / "kernels.py", Path(__file__), SRC / "microdex/sim/fast.py"):
        assert cache_subpath(str(source)) == _CacheLocator.get_suitable_cache_subpath(
            str(source))


def test_a_callee_that_cannot_be_read_forgets_the_kernels_once(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A callee file gone (a sourceless install, a file removed under a running checkout)
    must not make the import of the kernels' module fail, nor recompile them every time."""
    module = tmp_path / "kernels.py"
    module.write_text("")
    monkeypatch.setitem(sys.modules, "consts",
                        types.SimpleNamespace(__file__=str(tmp_path / "gone.py")))
    cache = tmp_path / "__pycache__"
    cache.mkdir()
    (cache / "kernels.step-12.py311.nbi").write_bytes(b"x")
    assert forget_if_callees_changed(str(module), ["consts"])
    (cache / "kernels.step-12.py311.nbi").write_bytes(b"x")
    assert not forget_if_callees_changed(str(module), ["consts"])
    assert (cache / "kernels.step-12.py311.nbi").exists()
