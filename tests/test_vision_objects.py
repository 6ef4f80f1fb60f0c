"""The object's pose from synthetic images of the paper's 220 µm square."""

import math

import numpy as np
import pytest

from microdex.errors import InputError
from microdex.model import Body, Pose
from microdex.vision import CameraModel, Optics, StationView, detect_object_pose, render

CAM = CameraModel()
UM = 1e-6
SQUARE = Body.square(220 * UM, 100 * UM, "silicon")
R_D = 3.5 * UM


def _angle_error(a: float, b: float, period: float) -> float:
    return abs((a - b + period / 2) % period - period / 2)


def _contact_tips(pose: Pose) -> np.ndarray:
    """Two fibres touching the left and right edges (a grasp), as the station shows them."""
    return pose.to_world(np.array([[-110 * UM - R_D, 20 * UM], [110 * UM + R_D, -15 * UM]]))


POSES = [
    (Pose(0.0, 110 * UM, 0.0), False),  # at rest on the substrate
    (Pose(-60 * UM, 111 * UM, 0.0), True),  # grasped at pick-up
    (Pose(35.2 * UM, 240.7 * UM, math.radians(12.5)), True),
    (Pose(-140 * UM, 300 * UM, math.radians(-33.0)), True),
    (Pose(120.4 * UM, 230 * UM, math.radians(44.0)), False),
    (Pose(3.3 * UM, 260 * UM, math.radians(61.0)), True),
    (Pose(-10 * UM, 280 * UM, math.radians(90.0)), True),
]


@pytest.mark.parametrize(("pose", "grasped"), POSES)
@pytest.mark.parametrize("noise", [2.0, 6.0])
def test_pose_of_the_220um_square(pose: Pose, grasped: bool, noise: float) -> None:
    tips = _contact_tips(pose) if grasped else np.zeros((0, 2))
    optics = Optics(noise_sigma=noise, blur_sigma_px=1.2)
    img = render(StationView.of(tips, R_D, SQUARE, pose), CAM, optics, np.random.default_rng(1))
    det = detect_object_pose(img, CAM, SQUARE)
    assert math.hypot(det.pose.x - pose.x, det.pose.y - pose.y) < 1 * UM
    assert math.degrees(_angle_error(det.pose.theta, pose.theta, math.pi / 2)) < 0.5
    assert -math.pi / 4 <= det.pose.theta < math.pi / 4
    assert np.allclose(det.side_lengths, 220 * UM, atol=1 * UM)


def test_rectangle_angle_modulo_180() -> None:
    body = Body.rectangle(300 * UM, 150 * UM, 100 * UM)
    for deg in (20.0, 110.0, -70.0):
        pose = Pose(0.0, 300 * UM, math.radians(deg))
        img = render(StationView.of(body=body, pose=pose), CAM, Optics(),
                     np.random.default_rng(2))
        det = detect_object_pose(img, CAM, body)
        assert det.period == pytest.approx(math.pi)
        assert math.degrees(_angle_error(det.pose.theta, pose.theta, math.pi)) < 0.5
        assert math.hypot(det.pose.x - pose.x, det.pose.y - pose.y) < 1 * UM


def test_no_object() -> None:
    img = render(StationView.of(), CAM, Optics(), np.random.default_rng(0))
    with pytest.raises(InputError) as err:
        detect_object_pose(img, CAM)
    assert "\n" not in str(err.value)
    tri = Body.polygon([(0, 0), (1e-4, 0), (0, 1e-4)], 1e-4)
    with pytest.raises(InputError, match="squares and rectangles"):
        detect_object_pose(img, CAM, tri)


def test_rolled_camera() -> None:
    # A camera turned 2° about its axis: the pose is still reported in the work frame.
    cam = CameraModel(roll=math.radians(2.0), origin_px=(500.0, 600.0))
    pose = Pose(30 * UM, 250 * UM, math.radians(17.0))
    img = render(StationView.of(body=SQUARE, pose=pose), cam, Optics(), np.random.default_rng(4))
    det = detect_object_pose(img, cam, SQUARE)
    assert math.hypot(det.pose.x - pose.x, det.pose.y - pose.y) < 1 * UM
    assert math.degrees(_angle_error(det.pose.theta, pose.theta, math.pi / 2)) < 0.5


@pytest.mark.parametrize(("gap_um", "deg", "blur"), [(4.0, 3.0, 1.0), (6.0, -2.0, 3.0),
                                                     (5.0, 1.0, 3.0)])
def test_pose_just_above_the_substrate(gap_um: float, deg: float, blur: float) -> None:
    # A grasped square lifted a few µm: the substrate's blurred line lies inside the bottom
    # edge's profiles, and a wide blur reaches past their windows. The 50 % crossing between
    # the windows' ends was off by 0.07° (4 µm, blur 1 px) and 0.36 µm (5 µm, blur 3 px).
    pose = Pose(10 * UM, (110 + gap_um) * UM, math.radians(deg))
    optics = Optics(noise_sigma=2.0, blur_sigma_px=blur)
    img = render(StationView.of(_contact_tips(pose), R_D, SQUARE, pose), CAM, optics,
                 np.random.default_rng(1))
    det = detect_object_pose(img, CAM, SQUARE)
    assert math.hypot(det.pose.x - pose.x, det.pose.y - pose.y) < 0.1 * UM
    assert math.degrees(_angle_error(det.pose.theta, pose.theta, math.pi / 2)) < 0.02
    # the blur is measured: the optics' σ with a pixel's area (variance 1/12 px²)
    assert det.blur_px == pytest.approx(math.hypot(blur, math.sqrt(1 / 12)), rel=0.1)
