"""The grid calibration (microdex.calibration, eq. (18)) on a station's own stages, each grid
centred where its finger stands."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from microdex.calibration.frames import Calibration
from microdex.calibration.procedure import Grid, calibrate_station
from microdex.model import FINGER_COUNT
from microdex.station.signals import shielded
from microdex.vision.camera_model import CameraModel
from microdex.vision.frame import Camera


def finger_positions(station: Any) -> NDArray[np.float64]:
    """Each finger's current base position in its actuator frame (3, 2), m."""
    return np.array([[station.axis(f, d).stage.position(station.axis(f, d).channel)
                      for d in "xy"] for f in range(FINGER_COUNT)])


def calibrate_on_station(station: Any, camera: Camera, camera_model: CameraModel,
                         shape: tuple[int, int], span: float,
                         on_point: Callable[[int, int, int], None] | None = None) -> Calibration:
    """Calibrate every finger of `station` (a `microdex.station.Station`), eq. (18).

    The operator first brings the three tips into the camera's view, apart; each finger's
    grid (`shape` points over `span` × `span`) is centred on where it stands, and it waits
    there while the others are calibrated, then returns there. A failure stops every axis.
    `on_point` as in `calibrate_station`.
    """
    start = finger_positions(station)
    grids = [Grid((float(x), float(y)), (span, span), shape).points() for x, y in start]
    try:
        cal = calibrate_station(station, camera, grids, camera_model, park=start,
                                on_point=on_point)
        for f, p in enumerate(start):
            station.move_finger_to(f, p)
    except BaseException:
        with shielded():  # a signal now must not cut the stop short
            station.stop_all()
        raise
    return cal
