"""The grid procedure on the synthetic rig, against the rig's ground truth."""

import math

import numpy as np
import pytest
from numpy.typing import ArrayLike

from microdex.calibration import (
    Calibration,
    FingerStage,
    Grid,
    SyntheticRig,
    Workspace,
    calibrate_station,
    mapping_error,
    select_moving_tip,
)
from microdex.errors import InputError
from microdex.model import Body, Pose, StationLayout
from microdex.vision import Optics

UM = 1e-6


class GlitchyStage:
    """Wraps the rig: every `every`-th move lands `error` off target (a lost step)."""

    def __init__(self, rig: SyntheticRig, every: int, error: float) -> None:
        self.rig, self.every, self.error, self.count = rig, every, error, 0
        self.glitched: list[tuple[int, int]] = []

    def move_finger_to(self, finger: int, xy_actuator: ArrayLike) -> None:
        self.count += 1
        p = np.asarray(xy_actuator, dtype=float)
        if self.count % self.every == 0:
            p = p + self.error * np.array([math.cos(self.count), math.sin(self.count)])
            self.glitched.append((finger, self.count))
        self.rig.move_finger_to(finger, p)


@pytest.fixture(scope="module")
def run() -> tuple[SyntheticRig, Calibration]:
    rig = SyntheticRig(optics=Optics(noise_sigma=3.0, blur_sigma_px=1.0), seed=4)
    cal = calibrate_station(rig, rig.camera, rig.grids((6, 6)), rig.camera_model,
                            park=rig.park_actuator)
    return rig, cal


def test_protocols() -> None:
    assert isinstance(SyntheticRig(), FingerStage)


def test_tip_detection_against_truth(run: tuple[SyntheticRig, Calibration]) -> None:
    rig, cal = run
    true = rig.true_calibration()
    for i, f in enumerate(cal.fingers):
        assert len(f.image) == 36  # every tip found; the parked fingers were ignored
        d = f.image - true.actuator_to_image(i, f.actuator)
        assert float(np.sqrt(np.mean(np.sum(d**2, axis=1)))) < 0.2


def test_reprojection_and_mapping(run: tuple[SyntheticRig, Calibration]) -> None:
    rig, cal = run
    assert all(r < 0.5 for r in cal.rms_px)
    true = rig.true_calibration()
    ws = Workspace().sample(41)
    for i in range(3):
        assert float(mapping_error(true, cal, i, ws).max()) < 1 * UM


def test_stage_repeatability_noise() -> None:
    # 0.5 px ≈ 0.47 µm of random stage error per point: still within 1 µm everywhere.
    rig = SyntheticRig(stage_noise=0.47 * UM / math.sqrt(2), seed=9)
    cal = calibrate_station(rig, rig.camera, rig.grids((7, 7)), rig.camera_model,
                            park=rig.park_actuator)
    true = rig.true_calibration()
    assert all(r < 0.6 for r in cal.rms_px)
    ws = Workspace().sample(41)
    assert max(float(mapping_error(true, cal, i, ws).max()) for i in range(3)) < 1 * UM


def test_ten_percent_bad_moves_are_rejected() -> None:
    rig = SyntheticRig(seed=2)
    stage = GlitchyStage(rig, every=10, error=40 * UM)
    cal = calibrate_station(stage, rig.camera, rig.grids((7, 7)), rig.camera_model,
                            park=rig.park_actuator)
    assert len(stage.glitched) >= 14  # 10 % of 147 grid moves (plus parking moves)
    true = rig.true_calibration()
    ws = Workspace().sample(41)
    for i, f in enumerate(cal.fingers):
        assert (~f.inliers).sum() >= 3
        assert float(mapping_error(true, cal, i, ws).max()) < 1 * UM


def test_object_in_view() -> None:
    # The 220 µm square left on the substrate while calibrating: tips passing over or along
    # it are harder to locate (a few lost, some ~1 px off) but the mapping holds.
    rig = SyntheticRig(seed=3)
    rig.body, rig.pose = Body.square(220 * UM, 100 * UM), Pose(0.0, 110 * UM)
    cal = calibrate_station(rig, rig.camera, rig.grids((6, 6)), rig.camera_model,
                            park=rig.park_actuator)
    true = rig.true_calibration()
    ws = Workspace().sample(41)
    for i, f in enumerate(cal.fingers):
        assert len(f.image) >= 0.8 * 36
        assert float(mapping_error(true, cal, i, ws).max()) < 1 * UM


def test_tip_holders_in_view() -> None:
    # All three tip holders drawn (defocused) behind their fibres, the others parked in view.
    rig = SyntheticRig(seed=6, layout=StationLayout())
    cal = calibrate_station(rig, rig.camera, rig.grids((5, 5)), rig.camera_model,
                            park=rig.park_actuator)
    true = rig.true_calibration()
    ws = Workspace().sample(41)
    for i, f in enumerate(cal.fingers):
        assert len(f.image) == 25
        d = f.image - true.actuator_to_image(i, f.actuator)
        assert float(np.sqrt(np.mean(np.sum(d**2, axis=1)))) < 0.2
        assert float(mapping_error(true, cal, i, ws).max()) < 1 * UM


def test_degenerate_grids() -> None:
    rig = SyntheticRig()
    line = np.column_stack([np.linspace(-0.2e-3, 0.2e-3, 7), np.zeros(7)])  # in view
    with pytest.raises(InputError) as err:
        calibrate_station(rig, rig.camera, [line] + rig.grids((3, 3))[1:], rig.camera_model)
    assert "finger 1" in str(err.value) and "collinear" in str(err.value)
    with pytest.raises(InputError, match="at least 4"):
        calibrate_station(rig, rig.camera, [g[:3] for g in rig.grids((3, 3))], rig.camera_model)
    with pytest.raises(InputError, match=r"grid\.shape"):
        Grid((9e-3, 9e-3), (1e-3, 1e-3), (1, 7))


def test_select_moving_tip() -> None:
    parked = np.array([[100.0, 100.0], [900.0, 100.0]])
    frames = [np.vstack([[50.0 + 10 * k, 300.0], parked]) for k in range(6)]
    frames[2] = parked.copy()  # the moving tip was not seen
    got = select_moving_tip(frames)
    assert np.isnan(got[2]).all()
    keep = [0, 1, 3, 4, 5]
    assert np.allclose(got[keep], [[50.0 + 10 * k, 300.0] for k in keep])
