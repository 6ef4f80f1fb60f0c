"""`microdex station status|reference|jog|home URL`: bring a station up after power-up."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from station_contract import smooth_plan
from test_station_command import write_plan
from typer.testing import CliRunner

from microdex.cli import app
from microdex.model.parts import StageLimits
from microdex.station import Fault, SimController
from microdex.station.emulators import LineServer, Mcs2Emulator, McsEmulator

SIGMA = StageLimits().sigma
"""Standard deviation of a settled position (m): a quarter of the 1.5 µm repeatability."""


def invoke(*args: str) -> tuple[int, str, str]:
    res = CliRunner().invoke(app, list(args))
    return res.exit_code, res.stdout, res.stderr


@contextmanager
def emulated(kind: str, referenced: bool = False) -> Iterator[tuple[SimController, str]]:
    """An emulated controller (six channels, real time) and its station URL."""
    ctrl = SimController(6, seed=3, referenced=referenced)
    server: LineServer = (McsEmulator if kind == "mcs" else Mcs2Emulator)(ctrl)
    server.start()
    try:
        yield ctrl, f"{kind}://{server.host}:{server.port}"
    finally:
        server.stop()


@pytest.mark.parametrize("kind", ["mcs", "mcs2"])
def test_reference_then_run_on_an_unreferenced_emulator(kind: str, tmp_path: Path) -> None:
    plan = write_plan(tmp_path / "plan.json", *smooth_plan(0.3, 31, amplitude=20e-6))
    with emulated(kind) as (ctrl, url):
        code, _, err = invoke("run", str(plan), "--station", url)
        assert code == 1 and "find the reference marks first" in err, err
        assert err.count("\n") == 1, err  # its one line
        code, out, err = invoke("station", "reference", url, "--direction", "backward")
        assert code == 0, err
        for ch in range(6):
            st = ctrl.state(ch)
            assert st.referenced and not st.moving
            # the mark is the physical 0: the axis settled there, within 5 sigma
            assert abs(ctrl.physical_position(ch)) < 5 * SIGMA
            assert any(f"channel {ch}: reference search backward" in e for _, e in ctrl.events)
        assert out.count(" yes ") == 6, out
        code, out, err = invoke("run", str(plan), "--station", url)
        assert code == 0, err
        assert out.count("tracking RMS") == 6


def test_status_reports_each_channel_as_json() -> None:
    with emulated("mcs2") as (ctrl, url):
        code, out, err = invoke("station", "status", url, "--json")
    assert code == 0, err
    rows = json.loads(out)
    assert [r["channel"] for r in rows] == list(range(6))
    assert [r["axis"] for r in rows[:2]] == ["finger 1 x", "finger 1 y"]
    for r in rows:
        assert r["referenced"] is False and r["moving"] is False and r["fault"] is None
        # read through the protocol in pm, printed in m: the controller's own reading
        assert r["position_m"] == pytest.approx(ctrl.position(r["channel"]), abs=1e-12)


def test_jog_moves_one_channel_by_the_distance() -> None:
    with emulated("mcs", referenced=True) as (ctrl, url):
        code, out, err = invoke("station", "jog", url, "2", "-150")
        assert code == 0, err
        assert abs(ctrl.physical_position(2) + 150e-6) < 5 * SIGMA
        assert out.strip() == f"channel 2 at {ctrl.position(2) * 1e6:.3f} µm"
        for ch in (0, 1, 3, 4, 5):  # no other channel moved
            assert abs(ctrl.physical_position(ch)) < 1e-12


@pytest.mark.parametrize(("args", "words"), [
    (["2", "9500"], "distance 9500 µm takes channel 2 from"),
    (["2", "-20000"], "outside its travel [-9.000000, 9.000000] mm"),
    (["2", "100", "--speed", "1500"], "--speed 1500 µm/s must be at least 0.1 µm/s and at"),
    (["2", "100", "--speed", "0.0004"], "--speed 0.0004 µm/s must be at least 0.1 µm/s"),
    (["2", "100", "--speed", "1e-300"], "--speed 1e-300 µm/s must be at least 0.1 µm/s"),
    (["7", "100"], "CHANNEL: 7 is not a channel of this station"),
    # the target was printed in full: a line of 330 digits
    (["2", "1e308"], "to 1e+305 mm, outside its travel"),
])
def test_jog_beyond_travel_or_speed_is_refused_before_motion(args: list[str],
                                                             words: str) -> None:
    with emulated("mcs", referenced=True) as (ctrl, url):
        code, _, err = invoke("station", "jog", url, *args)
        assert code == 2 and err.count("\n") == 1 and words in err, err
        assert all(abs(ctrl.physical_position(ch)) < 1e-12 for ch in range(6))
        assert all(not ctrl.state(ch).moving for ch in range(6))


@pytest.mark.parametrize("command", [["jog", "0", "10"], ["home"]])
def test_motion_on_an_unreferenced_station_is_refused(command: list[str]) -> None:
    with emulated("mcs2") as (ctrl, url):
        before = [ctrl.physical_position(ch) for ch in range(6)]
        code, _, err = invoke("station", command[0], url, *command[1:])
        assert code == 1 and "not referenced" in err and err.count("\n") == 1, err
        assert [ctrl.physical_position(ch) for ch in range(6)] == before


def test_home_brings_every_channel_to_its_mark() -> None:
    with emulated("mcs2", referenced=True) as (ctrl, url):
        for ch, um in ((0, "120"), (3, "-80"), (5, "40")):
            assert invoke("station", "jog", url, str(ch), um)[0] == 0
        code, _, err = invoke("station", "home", url)
        assert code == 0, err
        for ch in range(6):
            assert abs(ctrl.physical_position(ch)) < 5 * SIGMA


def test_a_vanishing_speed_on_the_simulator_is_refused_not_waited_for() -> None:
    code, _, err = invoke("station", "jog", "sim", "0", "10", "--speed", "1e-300")
    assert code == 2 and err.count("\n") == 1 and "at least 0.1 µm/s" in err, err


@pytest.mark.parametrize("command", [["jog", "sim", "0", "10"], ["reference", "sim"],
                                     ["home", "sim"]])
def test_a_timeout_beyond_the_plausible_is_one_line(command: list[str]) -> None:
    """1e308 s overflowed the count of polls: an OverflowError traceback."""
    code, _, err = invoke("station", *command, "--timeout", "1e308")
    assert code == 2 and err.count("\n") == 1, err
    assert err.startswith("error: --timeout: 1e+308 must be a positive number of seconds"), err


def test_bad_direction_is_one_line_and_exit_2() -> None:
    code, _, err = invoke("station", "reference", "sim", "--direction", "up")
    assert code == 2 and err.count("\n") == 1
    assert "--direction: 'up' must be forward or backward" in err, err


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_during_referencing_stops_every_axis(signum: int) -> None:
    with emulated("mcs") as (ctrl, url):  # the MCS does not stop on a dropped link
        proc = subprocess.Popen(
            [sys.executable, "-c", "from microdex.cli import app; app()", "station",
             "reference", url, "--speed", "20"], stdout=subprocess.PIPE,
            stderr=subprocess.PIPE, text=True)
        try:
            for _ in range(6000):  # until channel 0's search is under way (≤ 60 s)
                if ctrl.state(0).referencing or proc.poll() is not None:
                    break
                time.sleep(0.01)
            assert ctrl.state(0).referencing, "the search never started"
            proc.send_signal(signum)
            _, err = proc.communicate(timeout=60)
        finally:
            proc.kill()
        assert proc.returncode == 128 + signum, err
        assert f"interrupted by {signal.Signals(signum).name}" in err
        assert "Traceback" not in err and err.count("\n") == 1, err
        st = ctrl.state(0)
        assert not st.moving and not st.referenced  # stopped short of the mark
        for ch in range(6):  # every axis got its stop, not only the moving one
            assert not ctrl.state(ch).moving
            assert any(why == "stop" for _, why in ctrl.history(ch)), ch


def _assert_all_stopped(ctrl: SimController) -> None:
    """No channel moves and every one got a stop (the MCS emulator keeps moving when the
    link drops: the stops are the command's)."""
    for ch in range(6):
        assert not ctrl.state(ch).moving
        assert any(why == "stop" for _, why in ctrl.history(ch)), ch


def test_a_search_past_its_deadline_stops_every_axis() -> None:
    with emulated("mcs") as (ctrl, url):
        far = abs(ctrl.physical_position(0))
        assert far > 100e-6  # at 20 µm/s the search needs > 5 s, against a 0.3 s deadline
        code, _, err = invoke("station", "reference", url, "--speed", "20", "--timeout", "0.3")
        assert code == 1 and err.count("\n") == 1, err
        assert "mcs channel 0: reference not finished after 0.3 s" in err, err
        assert not ctrl.state(0).referenced
        assert [e for _, e in ctrl.events] == ["channel 0: reference search forward"]  # default
        _assert_all_stopped(ctrl)


def test_a_stall_during_referencing_stops_every_axis() -> None:
    with emulated("mcs") as (ctrl, url):
        ctrl.inject(Fault("stall", at=ctrl.clock.now() + 0.3, channel=0))
        code, _, err = invoke("station", "reference", url, "--speed", "20")
        assert code == 1 and err.count("\n") == 1, err
        assert "mcs channel 0: reference mark not found" in err, err
        assert not any(ctrl.state(ch).referenced for ch in range(6))  # none went on
        _assert_all_stopped(ctrl)


@pytest.mark.parametrize(("command", "usage"), [
    ("status", "station status [OPTIONS] URL"), ("reference", "station reference [OPTIONS] URL"),
    ("jog", "station jog [OPTIONS] URL CHANNEL DISTANCE"), ("home", "station home [OPTIONS] URL")])
def test_help_of_each_bringup_command(command: str, usage: str) -> None:
    res = CliRunner().invoke(app, ["station", command, "--help"], terminal_width=120)
    assert res.exit_code == 0 and usage in res.stdout, res.output
    assert "<bool>" not in res.stdout and "{" not in res.stdout


@pytest.mark.parametrize("command", [["jog", "2", "10"], ["home"]])
def test_motion_with_a_faulted_channel_is_refused(command: list[str]) -> None:
    with emulated("mcs2", referenced=True) as (ctrl, url):
        ctrl.inject(Fault("stall", at=ctrl.clock.now(), channel=2))
        time.sleep(0.01)
        before = [ctrl.physical_position(ch) for ch in range(6)]
        code, _, err = invoke("station", *command[:1], url, *command[1:])
        assert code == 1 and err.count("\n") == 1, err
        assert "channel fault: finger 2 x (channel 2):" in err, err
        assert [ctrl.physical_position(ch) for ch in range(6)] == before


def test_a_signal_during_the_stop_keeps_the_stop_failed_note() -> None:
    """A second signal held through `stop_all` comes out as the shield ends; the note of
    the stop that failed (here: the link is gone) must still be on what propagates."""
    from microdex.station import station_from_url
    from microdex.station.bringup import stopping_all
    from microdex.station.signals import StopSignal, StopSignals

    with emulated("mcs", referenced=True) as (ctrl, url):
        st = station_from_url(url)
        stop_all = st.stop_all

        def second_signal_then_stop() -> list[str]:
            signal.raise_signal(signal.SIGTERM)  # held by the shield
            return stop_all()

        st.stop_all = second_signal_then_stop  # type: ignore[method-assign]
        ctrl.inject(Fault("disconnect", at=ctrl.clock.now()))
        with StopSignals(), pytest.raises(StopSignal) as caught, stopping_all(st):
            raise KeyboardInterrupt
        notes = getattr(caught.value, "__notes__", [])
        assert len(notes) == 1 and notes[0].startswith("stop failed: "), notes
