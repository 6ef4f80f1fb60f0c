"""The digital twin's camera: the scene's [camera] clock (rate, latency) and image (noise,
blur, magnification); each frame shows the simulated state at its exposure instant."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from microdex.errors import InputError
from microdex.io import load_scene, scene_from_dict, scene_to_dict
from microdex.model import CameraSettings, Scene
from microdex.planning import Plan
from microdex.station import ManualClock, station_from_url
from microdex.station.errors import StationError
from microdex.station.executor import Executor
from microdex.station.twin import DigitalTwin, TwinRun
from microdex.vision import CameraClock, CameraModel, Optics, detect_object_pose

PIXEL_PITCH = 4.65e-6  # m: the sensor pixel of the station camera


def _one_line(e: pytest.ExceptionInfo[InputError], field: str) -> None:
    assert "\n" not in str(e.value) and str(e.value).startswith(field), str(e.value)


# ---- the clock, by hand -----------------------------------------------------------------

def test_clock_30_fps_50_ms_by_hand() -> None:
    c = CameraClock(30.0, 0.05)
    # t = 0.1 s: frames delivered at 0.05 and 0.0833 s; the newest was exposed at 1/30 s
    assert c.exposure_at(0.1) == pytest.approx(1 / 30, abs=1e-12)
    assert c.exposure_at(0.05) == 0.0  # the first frame arrives exactly at the latency
    assert c.exposure_at(0.05 + 1 / 30) == pytest.approx(1 / 30, abs=1e-12)  # on delivery
    assert c.exposure_at(0.05 + 1 / 30 - 1e-6) == 0.0  # a microsecond before it: frame 0
    assert c.exposure_at(1.0) == pytest.approx(28 / 30, abs=1e-12)  # (1 - 0.05) * 30 = 28.5
    assert c.next_delivery(0.0) == pytest.approx(0.05)
    assert c.next_delivery(0.1) == pytest.approx(0.05 + 2 / 30, abs=1e-12)
    assert c.next_delivery(0.05 + 1 / 30) == pytest.approx(0.05 + 1 / 30, abs=1e-12)
    exposures, deliveries = c.frame_times(0.0, 0.2)
    assert exposures == pytest.approx([0, 1 / 30, 2 / 30, 3 / 30, 4 / 30], abs=1e-12)
    assert deliveries == pytest.approx(exposures + 0.05, abs=1e-12)  # next: 0.2167 > 0.2
    e, d = c.frame_times(0.06, 0.08)
    assert e.size == 0 and d.size == 0  # between deliveries 0.05 and 0.0833


def test_clock_without_latency() -> None:
    c = CameraClock(100.0, 0.0)
    assert c.exposure_at(0.257) == pytest.approx(0.25, abs=1e-12)
    assert c.exposure_at(0.0) == 0.0
    assert c.next_delivery(0.2501) == pytest.approx(0.26, abs=1e-12)
    exposures, deliveries = c.frame_times(0.1, 0.13)
    assert exposures == pytest.approx([0.10, 0.11, 0.12, 0.13], abs=1e-12)
    assert deliveries == pytest.approx(exposures)


def test_clock_of_the_scene_settings_and_their_defaults() -> None:
    s = CameraSettings()
    assert CameraClock.of(s) == CameraClock(30.0, 0.05)
    # the defaults are the synthetic camera's own
    assert (s.noise, s.blur) == (Optics().noise_sigma, Optics().blur_sigma_px)
    assert s.magnification == CameraModel().magnification


@pytest.mark.parametrize(("rate", "latency", "field"), [
    (0.0, 0.05, "camera.rate"), (-30.0, 0.05, "camera.rate"), (20_000.0, 0.05, "camera.rate"),
    (math.nan, 0.05, "camera.rate"), (True, 0.05, "camera.rate"), (30.0, -1e-3, "camera.latency"),
    (30.0, 11.0, "camera.latency"), (30.0, math.inf, "camera.latency"),
])
def test_clock_rejects_bad_values(rate: float, latency: float, field: str) -> None:
    with pytest.raises(InputError) as e:
        CameraClock(rate, latency)
    _one_line(e, field)


def test_clock_rejects_bad_times() -> None:
    c = CameraClock(30.0, 0.05)
    with pytest.raises(InputError) as e:
        c.exposure_at(0.049)
    _one_line(e, "t")
    assert "before the first frame" in str(e.value)
    for bad in (math.nan, math.inf, 1e300):
        with pytest.raises(InputError):
            c.exposure_at(bad)
    with pytest.raises(InputError) as e:
        c.frame_times(1.0, 0.5)
    _one_line(e, "t1")
    with pytest.raises(InputError) as e:
        CameraClock(10_000.0, 0.0).frame_times(0.0, 1e6)  # 1e10 frames: over the budget
    _one_line(e, "budget samples")


# ---- the scene file ----------------------------------------------------------------------

def test_a_scene_without_camera_gets_the_defaults(paper_220: Scene) -> None:
    assert paper_220.camera == CameraSettings(rate=30.0, latency=0.05, noise=2.0, blur=1.0,
                                              magnification=5.0)


def test_camera_section_read_from_toml(tmp_path: Path) -> None:
    text = Path("src/microdex/examples/paper_220um.toml").read_text(encoding="utf-8")
    f = tmp_path / "cam.toml"
    f.write_text(text + '\n[camera]\nrate = 60\nlatency = "20 ms"\nnoise = 0.5\nblur = 2.5\n'
                 'magnification = 2.5\n', encoding="utf-8")
    cam = load_scene(f).camera
    assert cam == CameraSettings(rate=60.0, latency=0.02, noise=0.5, blur=2.5,
                                 magnification=2.5)
    partial = tmp_path / "partial.toml"
    partial.write_text(text + '\n[camera]\nlatency = "0.1 s"\n', encoding="utf-8")
    assert load_scene(partial).camera == CameraSettings(latency=0.1)


def test_camera_section_round_trips(paper_220: Scene) -> None:
    s = dataclasses.replace(paper_220, camera=CameraSettings(120.0, 0.0125, 0.7, 0.0, 10.0))
    assert scene_from_dict(scene_to_dict(s)) == s


@pytest.mark.parametrize(("key", "value", "field"), [
    ("rate", 0, "camera.rate"), ("rate", 20_000, "camera.rate"), ("rate", -30, "camera.rate"),
    ("rate", "30 Hz", "camera.rate"), ("latency", "50", "camera.latency"),
    ("latency", "50 um", "camera.latency"), ("latency", 0.05, "camera.latency"),
    ("latency", "-5 ms", "camera.latency"), ("latency", "11 s", "camera.latency"),
    ("noise", -1, "camera.noise"), ("noise", 300, "camera.noise"), ("blur", 60, "camera.blur"),
    ("blur", "2 px", "camera.blur"), ("magnification", 0, "camera.magnification"),
    ("magnification", -5, "camera.magnification"), ("fps", 30, "camera.fps"),
    ("magnification", 1e-9, "camera.magnification"), ("magnification", 1e9, "camera.magnification"),
])
def test_camera_section_rejects_bad_values(paper_220: Scene, key: str, value: object,
                                           field: str) -> None:
    d = scene_to_dict(paper_220)
    d["camera"] = {key: value}
    with pytest.raises(InputError) as e:
        scene_from_dict(d)
    _one_line(e, field)


def test_camera_section_must_be_a_table(paper_220: Scene) -> None:
    d = scene_to_dict(paper_220)
    d["camera"] = 30
    with pytest.raises(InputError) as e:
        scene_from_dict(d)
    _one_line(e, "[camera]")


# ---- the twin's frames --------------------------------------------------------------------

def _station(scene: Scene):
    limits = dataclasses.replace(scene.stages, repeatability=0.1e-6)
    return station_from_url("sim", clock=ManualClock(), limits=limits, seed=0)


def _run_snapping(scene: Scene, plan: Plan, at: list[float], refresh: int = 25
                  ) -> tuple[DigitalTwin, TwinRun, list[tuple[float, object]]]:
    """Run `plan` on a twin of `scene`, snapping its camera at the first tick at or after
    each plan time of `at` (while the run goes on)."""
    twin = DigitalTwin(scene, _station(scene), refresh=refresh)
    cam = twin.camera()
    todo = sorted(at)
    frames: list[tuple[float, object]] = []

    def measured(t: float, q: np.ndarray) -> None:
        twin.on_measured(t, q)
        now = twin.now()
        if todo and now >= todo[0]:
            todo.pop(0)
            frames.append((now, cam.snap()))

    twin.follow(plan)
    result = Executor(twin.station, on_measured=measured).run(plan.samples.t, plan.samples.base)
    assert not todo, todo
    return twin, twin.finish(result), frames


def _pose_at(run: TwinRun, t: float) -> np.ndarray:
    return np.array([np.interp(t, run.trace.t, run.trace.obj_pose[:, k]) for k in range(3)])


def _angle_gap(a: float, b: float, period: float) -> float:
    return abs((a - b + period / 2) % period - period / 2)


@pytest.fixture(scope="module")
def rotating(paper_220: Scene, paper_220_plan: Plan):
    rotate = next(p for p in paper_220_plan.phases if p.name == "rotate")
    span = rotate.t_end - rotate.t_start
    # three snaps in the first rotation, the last two 2 frame periods apart (the third is
    # then taken from the live trace the second left, which reaches beyond its exposure)
    at = [rotate.t_start + 0.4 * span, rotate.t_start + 0.6 * span,
          rotate.t_start + 0.6 * span + 2 / 30]
    return _run_snapping(paper_220, paper_220_plan, at)


def test_frames_are_exposed_on_the_scene_clock(rotating) -> None:
    _, _, frames = rotating
    assert len({frame.timestamp for _, frame in frames}) == len(frames)
    for now, frame in frames:
        k = math.floor((now - 0.05) * 30 + 1e-9)  # the newest frame delivered by `now`
        assert frame.timestamp == pytest.approx(k / 30, abs=1e-12)
        assert 0.05 <= now - frame.timestamp < 0.05 + 1 / 30 + 1e-12


def test_frames_show_the_object_at_their_exposure_instant(rotating, paper_220: Scene) -> None:
    twin, run, frames = rotating
    model = twin.camera().model
    for now, frame in frames:
        found = detect_object_pose(frame.image, model, paper_220.body)
        exposed, current = _pose_at(run, frame.timestamp), _pose_at(run, now)
        p = found.period
        assert math.hypot(found.pose.x - exposed[0], found.pose.y - exposed[1]) < 0.5e-6
        assert _angle_gap(found.pose.theta, exposed[2], p) < math.radians(0.2)
        # the object turns fast: at the frame's delivery it is far from where it was seen
        assert _angle_gap(found.pose.theta, current[2], p) > math.radians(5.0)


def _two_frames_at_rest(paper_220: Scene, paper_220_plan: Plan, camera: CameraSettings
                        ) -> tuple[DigitalTwin, np.ndarray, np.ndarray]:
    scene = dataclasses.replace(paper_220, camera=camera)
    twin = DigitalTwin(scene, _station(scene), refresh=0)
    twin.run(paper_220_plan)
    cam = twin.camera()
    # delivered at 0.1 s, exposed at 1/30 s: the object at rest, the fibres still parked
    a, b = cam.snap(0.1), cam.snap(0.1)
    assert a.timestamp == b.timestamp == pytest.approx(1 / 30)
    return twin, a.image.astype(float), b.image.astype(float)


@pytest.fixture(scope="module", params=[CameraSettings(noise=4.0, blur=2.0, magnification=2.5),
                                        CameraSettings(noise=0.5, blur=3.0, magnification=10.0)],
                ids=["noise4-blur2-x2.5", "noise0.5-blur3-x10"])
def custom_frames(request: pytest.FixtureRequest, paper_220: Scene, paper_220_plan: Plan):
    cam = request.param
    return (cam, *_two_frames_at_rest(paper_220, paper_220_plan, cam))


def test_twin_frames_have_the_scene_noise(custom_frames) -> None:
    cam, _, a, b = custom_frames
    patch = (slice(20, 220), slice(20, 220))  # background, top left: nothing is drawn there
    sigma = float(np.std(a[patch] - b[patch])) / math.sqrt(2)  # the same scene, two draws
    assert sigma == pytest.approx(cam.noise, rel=0.2)


def _row_profile(scene: Scene, cam: CameraSettings, a: np.ndarray, b: np.ndarray
                 ) -> tuple[np.ndarray, float, float]:
    """Mean grey level of 21 rows through the resting object's centre, and the u of its left
    and right edges by hand from the magnification."""
    mpp = PIXEL_PITCH / cam.magnification
    pose = scene.initial_pose
    half = float(scene.body.edge_lengths[0]) / 2
    v = round(640.0 - pose.y / mpp)  # CameraModel's default origin (511.5, 640), y up
    rows = np.vstack([a[v - 10: v + 11], b[v - 10: v + 11]]).mean(axis=0)
    return rows, 511.5 + (pose.x - half) / mpp, 511.5 + (pose.x + half) / mpp


def _crossing(profile: np.ndarray, lo: int, hi: int, share: float) -> float:
    """Sub-pixel u where the falling profile on [lo, hi) crosses `share` of its step."""
    seg = profile[lo:hi]
    top, bottom = seg[:4].mean(), seg[-4:].mean()
    level = top - share * (top - bottom)
    i = int(np.argmax(seg < level))
    return lo + i - 1 + (seg[i - 1] - level) / (seg[i - 1] - seg[i])


def test_twin_frames_have_the_scene_magnification_and_blur(custom_frames,
                                                           paper_220: Scene) -> None:
    cam, _, a, b = custom_frames
    rows, left, right = _row_profile(paper_220, cam, a, b)
    width = 12  # px each side of an edge: 6 blur σ
    u_left = _crossing(rows, round(left) - width, round(left) + width, 0.5)
    u_right = _crossing(rows[::-1], len(rows) - 1 - round(right) - width,
                        len(rows) - 1 - round(right) + width, 0.5)
    u_right = len(rows) - 1 - u_right
    assert u_left == pytest.approx(left, abs=0.3)
    assert u_right - u_left == pytest.approx(220e-6 * cam.magnification / PIXEL_PITCH, abs=0.3)
    # a Gaussian-blurred step crosses 15.9 % and 84.1 % of its height one σ either side of
    # the edge; the pixels' own area adds 1/12 px² (a 1 px box) to σ²
    lo, hi = round(left) - width, round(left) + width
    spread = (_crossing(rows, lo, hi, 0.8413) - _crossing(rows, lo, hi, 0.1587)) / 2
    assert spread == pytest.approx(math.sqrt(cam.blur**2 + 1 / 12), rel=0.1)


def test_snap_after_the_newest_tick_is_refused(paper_220: Scene, paper_220_plan: Plan) -> None:
    twin = DigitalTwin(paper_220, _station(paper_220), refresh=0)
    run = twin.run(paper_220_plan)
    end = float(run.trace.t[-1])
    with pytest.raises(StationError, match="no state at"):
        twin.camera().snap(end + 1.0)


def test_trace_state_interpolates_by_time() -> None:
    from types import SimpleNamespace

    from microdex.station.twin_camera import trace_state

    base = np.zeros((3, 3, 2))
    tip = np.zeros((3, 3, 2))
    tip[:, 0, 0] = [0.0, 4e-6, 4e-6]
    trace = SimpleNamespace(t=np.array([0.0, 0.1, 0.3]), tip=tip, base=base,
                            obj_pose=np.array([[0.0, 0.0, 0.0], [2e-6, 1e-6, 0.2],
                                               [2e-6, 5e-6, 0.4]]))
    s = trace_state(trace, 0.025)  # a quarter of the way from sample 0 to sample 1
    assert (s.pose.x, s.pose.y, s.pose.theta) == pytest.approx((0.5e-6, 0.25e-6, 0.05))
    assert s.tips[0, 0] == pytest.approx(1e-6)
    s = trace_state(trace, 0.25)  # three quarters from sample 1 to sample 2
    assert (s.pose.y, s.pose.theta) == pytest.approx((4e-6, 0.35))
    assert trace_state(trace, -1.0).pose.theta == 0.0  # before the trace: its first sample
    assert trace_state(trace, 9.0).pose.theta == pytest.approx(0.4)  # after: its last
