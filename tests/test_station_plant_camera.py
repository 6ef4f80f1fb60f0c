"""A camera that stops delivering frames in the middle of a closed loop on stages.

Two ways it shows: a camera whose stream stalled still hands out its newest frame, the one
exposed before the stall (`FrozenTwinCamera`: the twin's camera that delivers no frame
after its n-th), and a camera whose grab times out raises (`DeadTwinCamera`). Neither may
let the supervisor correct the fingers from an old image, nor end the command with a
traceback: the run stops in one line, every axis at rest, its log complete.

Truth: the emulated controller's own channel state; the cameras are the digital twin's,
rendering the simulated state, with the one change named.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from station_contract import Backend, make_backend, station_on
from typer.testing import CliRunner

from microdex import load_scene
from microdex.cli import app
from microdex.planning import Plan, plan
from microdex.station import SimController
from microdex.station.closed_loop import ClosedLoopRun
from microdex.station.emulators import Mcs2Emulator
from microdex.station.station_plant import StationPlant
from microdex.station.twin import DigitalTwin
from microdex.station.twin_camera import TwinCamera
from microdex.vision import Frame

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENE = load_scene(EXAMPLES / "paper_220um.toml")
SEED = 3
DELIVERED = 4  # frames before the camera stops: the tare and the first squeeze look


class FrozenTwinCamera(TwinCamera):
    """The twin's camera delivering `delivered` frames, then none: `snap` gives the newest
    frame delivered, exposed before the stall, as a stalled camera's stream does."""

    delivered = DELIVERED

    def snap(self, t: float | None = None) -> Frame:
        if self.delivered > 0:
            self.delivered -= 1
            self.last = self._now() if t is None else t
        return super().snap(self.last)


class DeadTwinCamera(TwinCamera):
    """The twin's camera whose grab times out after `delivered` frames."""

    delivered = DELIVERED

    def snap(self, t: float | None = None) -> Frame:
        if self.delivered <= 0:
            raise TimeoutError("camera: no frame within 1 s")
        self.delivered -= 1
        return super().snap(t)


@pytest.fixture(scope="module")
def nominal() -> Plan:
    return plan(SCENE)


@pytest.fixture()
def emulator() -> Any:
    b = make_backend("mcs2-emulator", seed=SEED, referenced=True)
    try:
        yield b
    finally:
        b.close()


def check_at_rest(b: Backend) -> None:
    ctrl = b.controller
    assert ctrl is not None
    ctrl.clock.sleep(0.5)
    assert not any(ctrl.state(ch).moving for ch in range(6))
    assert all(ctrl.physical_velocity(ch) == 0.0 for ch in range(6))


def test_a_camera_that_stops_delivering_stops_the_run_not_corrects_from_an_old_frame(
        nominal: Plan, emulator: Backend, tmp_path: Path) -> None:
    """It used to go on: every later look measured the object where it was before the
    stall, and the fingers were corrected (moved) from that."""
    log = tmp_path / "run.jsonl"
    loop = ClosedLoopRun(nominal, log, SEED, station=station_on(emulator))
    plant = loop.plant
    assert isinstance(plant, StationPlant)
    plant.camera = FrozenTwinCamera(plant.scene, plant.twin.state_at, plant.twin.now, seed=0)
    out = loop.run()
    assert out.run.stopped is not None and "\n" not in out.run.stopped
    assert "stopped delivering" in out.run.stopped, out.run.stopped
    assert out.frames == DELIVERED  # no frame taken after the stall
    check_at_rest(emulator)
    records = [json.loads(ln) for ln in log.read_text().splitlines()]
    assert records[-1]["type"] == "final" and records[-1]["status"] == "fault"
    assert "stopped delivering" in records[-1]["error"]


def test_a_camera_that_times_out_ends_the_command_in_one_line(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A grab's TimeoutError (no MicrodexError) escaped `microdex run --closed-loop` as a
    traceback, after the plant had stopped the axes and the log was complete."""
    plan_file = tmp_path / "p.json"
    r = CliRunner().invoke(app, ["plan", str(EXAMPLES / "paper_220um.toml"), "-o",
                                 str(plan_file)])
    assert r.exit_code == 0, r.output

    def dead_camera(twin: DigitalTwin, model: Any = None, optics: Any = None,
                    seed: int | None = 0) -> TwinCamera:
        camera = DeadTwinCamera(twin.scene, twin.state_at, twin.now, model, optics, seed)
        camera.delivered = 0  # dead at the tare, before a move: no link check on the way
        return camera

    monkeypatch.setattr(DigitalTwin, "camera", dead_camera)
    ctrl = SimController(6, referenced=True, seed=SEED)  # real clock, like the command
    log = tmp_path / "run.jsonl"
    with Mcs2Emulator(ctrl) as emu:
        r = CliRunner().invoke(app, ["run", str(plan_file), "--closed-loop", "--station",
                                     f"mcs2://127.0.0.1:{emu.port}", "--camera", "twin",
                                     "--log", str(log)])
        stopped = [ch for ch in range(6) if any(why == "stop" for _, why in ctrl.history(ch))]
    assert r.exception is None or isinstance(r.exception, SystemExit), repr(r.exception)
    assert r.exit_code == 1, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "TimeoutError" in lines[0] and "no frame" in lines[0], lines
    assert stopped == list(range(6))
    assert not any(ctrl.state(ch).moving for ch in range(6))
    records = [json.loads(ln) for ln in log.read_text().splitlines()]
    assert records[-1]["type"] == "final" and records[-1]["status"] == "fault"
    assert "no frame" in records[-1]["error"]
