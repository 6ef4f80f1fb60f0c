"""The grid procedure on a station's own stages (the path of `--camera opencv:N --station`)."""

from __future__ import annotations

import numpy as np
import pytest
from typer.testing import CliRunner

from microdex.cli import app
from microdex.station import ManualClock, station_from_url
from microdex.station.grid_calibration import calibrate_on_station, finger_positions
from microdex.vision import StationView, SyntheticCamera
from microdex.vision.camera_model import CameraModel

START = np.array([[-250e-6, 250e-6], [0.0, 350e-6], [250e-6, 250e-6]])


def _station_in_view() -> tuple[object, SyntheticCamera]:
    # no calibration on the station: its actuator frames are the work frame, which the
    # camera sees through its model; the operator has put the three tips in view, apart
    station = station_from_url("sim", clock=ManualClock(), seed=3)
    for f, p in enumerate(START):
        station.move_finger_to(f, p)
    camera = SyntheticCamera(lambda: StationView.of(finger_positions(station)),
                             model=CameraModel(), seed=5)
    return station, camera


def test_calibration_on_a_station_recovers_its_frames() -> None:
    station, camera = _station_in_view()
    cal = calibrate_on_station(station, camera, camera.model, (5, 5), 150e-6)
    assert len(cal.fingers) == 3
    grid = np.stack(np.meshgrid(np.linspace(-75e-6, 75e-6, 7),
                                np.linspace(-75e-6, 75e-6, 7)), -1).reshape(-1, 2)
    for f in range(3):
        assert cal.fingers[f].rms_px < 0.5
        pts = START[f] + grid
        # the stages' positioning error (sigma 0.375 um) is in the observations
        assert np.abs(cal.actuator_to_work(f, pts) - pts).max() < 1.5e-6
    assert np.allclose(finger_positions(station), START, atol=2e-6)  # back where they were


def test_a_failure_mid_calibration_stops_every_axis() -> None:
    station, camera = _station_in_view()
    snaps = 0

    def snap_then_fail() -> object:
        nonlocal snaps
        snaps += 1
        if snaps == 7:
            raise RuntimeError("camera unplugged")
        return StationView.of(finger_positions(station))

    broken = SyntheticCamera(snap_then_fail, model=camera.model)
    with pytest.raises(RuntimeError, match="unplugged"):
        calibrate_on_station(station, broken, camera.model, (5, 5), 150e-6)
    assert not any(a.stage.status(a.channel).moving for a in station.axes)
    ctrl = station.axes[0].stage.controller  # type: ignore[attr-defined]
    assert all(any(why == "stop" for _, why in ctrl.history(a.channel)) for a in station.axes)


def test_cli_opencv_needs_a_station_and_station_needs_opencv() -> None:
    res = CliRunner().invoke(app, ["calibrate", "--camera", "opencv:0"])
    assert res.exit_code == 2 and "--station" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    res = CliRunner().invoke(app, ["calibrate", "--camera", "synthetic", "--station", "sim"])
    assert res.exit_code == 2 and "opencv:INDEX only" in res.stderr
