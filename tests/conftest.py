"""Shared fixtures (the shipped example scenes) and the session's Ctrl-C disposition."""

import importlib
import signal
import sys
from pathlib import Path

import pytest

from microdex.io import load_scene
from microdex.model import Scene
from microdex.planning import Plan, plan
from microdex.sim import Trace, simulate

EXAMPLES = Path(__file__).resolve().parent.parent / "examples"


def pytest_configure(config: pytest.Config) -> None:
    """Ctrl-C acts as in a terminal, for the session and every command it starts. A shell
    starts a background job (`pytest &`, nohup, some CI runners) with SIGINT ignored, and
    children inherit that: the emulators' and the commands' Ctrl-C tests then wait in vain
    for their child to stop, and a shield re-raises its held SIGINT into nothing."""
    if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(scope="session")
def examples_dir() -> Path:
    return EXAMPLES


@pytest.fixture(scope="session")
def paper_220() -> Scene:
    return load_scene(EXAMPLES / "paper_220um.toml")


@pytest.fixture(scope="session")
def paper_design() -> Scene:
    return load_scene(EXAMPLES / "paper_design.toml")


@pytest.fixture(scope="session")
def su8_400() -> Scene:
    return load_scene(EXAMPLES / "su8_400um.toml")


@pytest.fixture(scope="session")
def paper_220_plan(paper_220: Scene) -> Plan:
    """The planner's plan of the reference case, made once per session."""
    return plan(paper_220)


@pytest.fixture(scope="session")
def paper_220_trace(paper_220_plan: Plan) -> Trace:
    """The simulated run of that plan."""
    return simulate(paper_220_plan)


@pytest.fixture(params=["numpy", "compiled"])
def kernels_path(request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch) -> str:
    """The planner's numpy code ("numpy": numba hidden from sys.modules) or its compiled
    kernels ("compiled": numba imported), as microdex.kernels.numba_loaded decides."""
    if request.param == "numpy":
        monkeypatch.delitem(sys.modules, "numba", raising=False)
    else:
        importlib.import_module("numba")
    return str(request.param)
