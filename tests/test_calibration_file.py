"""The calibration file: versioned JSON, atomic writes, one-line errors naming the field."""

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from microdex.calibration import SyntheticRig, fit_homography
from microdex.calibration.frames import Calibration, FingerCalibration
from microdex.errors import InputError
from microdex.io import calibration_to_dict, load_calibration, save_calibration


@pytest.fixture(scope="module")
def calibration() -> Calibration:
    rig = SyntheticRig()
    true = rig.true_calibration()
    rng = np.random.default_rng(0)
    fingers = []
    for i, grid in enumerate(rig.grids((4, 4))):
        img = true.actuator_to_image(i, grid) + rng.normal(0, 0.3, grid.shape)
        fingers.append(FingerCalibration.from_fit(fit_homography(grid, img), grid, img))
    return Calibration(rig.camera_model, tuple(fingers), "2026-12-12T08:00:00+00:00")


def test_round_trip(tmp_path: Path, calibration: Calibration) -> None:
    path = save_calibration(calibration, tmp_path / "calib.json")
    doc = json.loads(path.read_text())
    assert doc["format"] == "microdex.calibration"
    assert doc["version"] == 1
    assert doc["date"] == "2026-12-12T08:00:00+00:00"
    assert len(doc["fingers"][0]["homography"]) == 3
    assert doc["fingers"][2]["finger"] == 3
    assert doc["camera"]["pixel_pitch_m"] == 4.65e-6
    back = load_calibration(path)
    assert back.camera == calibration.camera
    for a, b in zip(back.fingers, calibration.fingers, strict=True):
        assert np.array_equal(a.homography, b.homography)
        assert np.array_equal(a.residuals_px, b.residuals_px)
        assert np.array_equal(a.inliers, b.inliers)
        assert np.array_equal(a.actuator, b.actuator)
        assert a.rms_px == b.rms_px
    p = np.array([1e-4, 2e-4])
    assert np.array_equal(back.work_to_actuator(1, p), calibration.work_to_actuator(1, p))


def test_atomic_replace(tmp_path: Path, calibration: Calibration) -> None:
    target = tmp_path / "calib.json"
    target.write_text("old")
    save_calibration(calibration, target)
    assert load_calibration(target).date == calibration.date
    assert sorted(p.name for p in tmp_path.iterdir()) == ["calib.json"]  # no temp file left


def _edit(calibration: Calibration, change: object) -> dict:
    doc = calibration_to_dict(calibration)
    change(doc)  # type: ignore[operator]
    return doc


CASES = [
    (lambda d: d.update(format="other"), "format"),
    (lambda d: d.update(version=99), "version"),
    (lambda d: d.pop("date"), "date"),
    (lambda d: d.update(date="yesterday"), "date"),
    (lambda d: d.pop("camera"), "camera"),
    (lambda d: d["camera"].update(magnification=-5), "camera.magnification"),
    (lambda d: d["camera"].update(width_px=10.5), "camera.width_px"),
    (lambda d: d.update(fingers=[]), "fingers"),
    (lambda d: d["fingers"][1].pop("homography"), "fingers[1].homography"),
    (lambda d: d["fingers"][1].update(homography=[[1, 0, 0], [0, 1, 0]]),
     "fingers[1].homography"),
    (lambda d: d["fingers"][0].update(homography=[[1, 0, 0], [0, 1, 0], [0, 0, "x"]]),
     "fingers[0].homography[2][2]"),
    (lambda d: d["fingers"][0].update(homography=[[0, 0, 0]] * 3), "fingers[0].homography"),
    (lambda d: d["fingers"][2].update(rms_px="small"), "fingers[2].rms_px"),
    (lambda d: d["fingers"][2].update(finger=7), "fingers[2].finger"),
    (lambda d: d["fingers"][0].update(residuals_px=[0.1, None]), "fingers[0].residuals_px[1]"),
    (lambda d: d["fingers"][0].update(inliers=[True]), "fingers[0].inliers"),
]


@pytest.mark.parametrize(("change", "field"), CASES)
def test_malformed_file(tmp_path: Path, calibration: Calibration, change: object,
                        field: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_edit(calibration, change)))
    with pytest.raises(InputError) as err:
        load_calibration(path)
    assert err.value.field == field
    assert "\n" not in str(err.value)


def test_not_json_and_missing(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        load_calibration(bad)
    with pytest.raises(InputError, match="cannot be read"):
        load_calibration(tmp_path / "absent.json")
    bad.write_text("[1, 2]")
    with pytest.raises(InputError, match="JSON object"):
        load_calibration(bad)
    bad.write_text('{"format": "microdex.calibration", "version": 1, "date": NaN}')
    with pytest.raises(InputError, match="date"):
        load_calibration(bad)


def test_undated_calibration_is_dated_on_save(tmp_path: Path) -> None:
    true = SyntheticRig().true_calibration()
    assert true.date == ""
    back = load_calibration(save_calibration(true, tmp_path / "t.json"))
    assert back.date.endswith("+00:00")
    p = np.array([1e-4, 3e-4])
    assert np.allclose(back.work_to_actuator(2, p), true.work_to_actuator(2, p), atol=1e-15)


@pytest.mark.parametrize(("kind", "words"), [
    ("binary", "is binary"), ("latin-1", "not UTF-8"), ("utf-16", "UTF-16"),
    ("nested", "budget depth"), ("long integer", "5000 digits"), ("empty", "not valid JSON")])
def test_hostile_file_is_one_line(tmp_path: Path, calibration: Calibration, kind: str,
                                  words: str) -> None:
    text = json.dumps(calibration_to_dict(calibration))
    data = {"binary": bytes(range(256)),
            "latin-1": text.replace("microdex", "micródex").encode("latin-1"),
            "utf-16": text.encode("utf-16"),
            "nested": ("[" * 100_000 + "]" * 100_000).encode(),
            "long integer": text.replace('"version": 1', '"version": ' + "7" * 5000).encode(),
            "empty": b""}[kind]
    path = tmp_path / "bad.json"
    path.write_bytes(data)
    with pytest.raises(InputError, match=words) as err:
        load_calibration(path)
    assert "\n" not in str(err.value) and "bad.json" in str(err.value)


def test_homographies_near_the_float_limit_load_without_a_warning(
        tmp_path: Path, calibration: Calibration) -> None:
    """A homography is defined up to scale: scaled by 1e300 it maps as before (its
    determinant overflows, silently); one whose rows overflow together is singular."""
    h = calibration.fingers[1].homography
    scaled = (h * (1e300 / abs(h).max())).tolist()
    overflowing = [[1e308, 1e308, 0], [1e308, 1e308, 0], [0, 0, 1]]
    path = tmp_path / "cal.json"
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a RuntimeWarning would print before the error line
        path.write_text(json.dumps(_edit(calibration, lambda d: d["fingers"][1].update(
            homography=scaled))))
        p = np.array([1e-4, 2e-4])
        np.testing.assert_allclose(load_calibration(path).work_to_actuator(1, p),
                                   calibration.work_to_actuator(1, p), rtol=1e-12)
        path.write_text(json.dumps(_edit(calibration, lambda d: d["fingers"][1].update(
            homography=overflowing))))
        with pytest.raises(InputError) as err:
            load_calibration(path)
    assert err.value.field == "fingers[1].homography"


@pytest.mark.parametrize("number", [True, 1.0])
def test_a_finger_number_is_an_integer(tmp_path: Path, calibration: Calibration,
                                       number: object) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(_edit(calibration, lambda d: d["fingers"][0].update(
        finger=number))))
    with pytest.raises(InputError) as err:
        load_calibration(path)
    assert err.value.field == "fingers[0].finger"
