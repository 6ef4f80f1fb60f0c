"""`microdex calibrate`: run the grid calibration, eqs. (18)–(19), and write the file."""

from __future__ import annotations

import re
from collections.abc import Callable
from contextlib import nullcontext
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from microdex.cli.errors import check_not_an_input, check_writable, one_line_errors
from microdex.errors import InputError

if TYPE_CHECKING:
    from microdex.calibration.frames import Calibration
    from microdex.vision.camera_model import CameraModel


def _grid_shape(text: str) -> tuple[int, int]:
    m = re.fullmatch(r"\s*(\d+)\s*[xX×]\s*(\d+)\s*", text)
    if not m:
        raise InputError("--grid", text, "must read NXxNY, e.g. 7x7")
    return int(m.group(1)), int(m.group(2))


def _summary(cal: Calibration) -> None:
    """Print one line per finger: reprojection RMS and points used; then the stage speed
    a plan may use under this calibration."""
    import math

    from microdex.calibration.axis_gain import axis_speed_gain
    from microdex.calibration.synthetic_rig import Workspace
    from microdex.model import StageLimits

    for i, f in enumerate(cal.fingers):
        used = int(f.inliers.sum()) if len(f.inliers) else 0
        typer.echo(f"finger {i + 1}: rms {f.rms_px:.3f} px, {used}/{len(f.inliers)} points")
    ws = Workspace().sample(21)
    gains = [axis_speed_gain(cal, i, ws) for i in range(len(cal.fingers))]
    k = max(range(len(gains)), key=gains.__getitem__)
    v = StageLimits().velocity * 1e3
    typer.echo(f"stage axes move up to {gains[k]:.4f} x the work frame's speed (finger "
               f"{k + 1}, over the workspace): for {v:g} mm/s stages plan with "
               f'stages.velocity = "{math.floor(v / gains[k] * 1e3) / 1e3:g} mm/s" or less')


def run_calibrate(camera: str, output: Path, grid: str, seed: int, check: Path | None,
                  station: str | None = None, span: str | None = None,
                  magnification: float | None = None, progress: bool = False) -> None:
    """The command's work, raising MicrodexError on bad input (imports kept lazy: fast CLI);
    `progress` forces plain progress lines on stderr (see microdex.cli.progress)."""
    import numpy as np

    from microdex.calibration.frames import mapping_error
    from microdex.calibration.procedure import calibrate_station
    from microdex.calibration.synthetic_rig import SyntheticRig, Workspace
    from microdex.cli.progress import CalibrationProgress, progress_mode
    from microdex.io import parse_quantity
    from microdex.io.calib_file import load_calibration, save_calibration
    from microdex.io.calib_replay import calibrate_from_folder
    from microdex.io.text_input import path_text
    from microdex.model import FINGER_COUNT

    if check is not None:
        if magnification is not None:
            raise InputError("--magnification", magnification, "is not used by --check (the "
                             "file's camera holds its own)")
        cal = load_calibration(check)
        typer.echo(f"{check}: valid calibration of {len(cal.fingers)} fingers, {cal.date}")
        _summary(cal)
        return
    check_writable("--output", str(output))  # before the grid: -o PIPE ran it all first
    if camera.startswith("replay:"):
        replay = Path(camera[len("replay:"):])
        check_not_an_input("--output", output, {"replay positions file": replay / "positions.json",
                                                "replay camera file": replay / "camera.json"})
    shape = _grid_shape(grid)
    source = _opencv_source(camera)
    if station is not None and source is None:
        raise InputError("--station", station, "moves the fingers for --camera opencv:INDEX "
                         "only (the synthetic rig and a replay bring their own)")
    if span is not None and source is None:
        raise InputError("--span", span, "is for --camera opencv only (the synthetic rig's "
                         "grids cover its workspace, a replay's are recorded)")
    if magnification is not None and camera.startswith("replay:"):
        raise InputError("--magnification", magnification, "is for --camera synthetic and "
                         "opencv (a replay folder's camera.json sets its camera)")
    mode = progress_mode(progress)
    if camera == "synthetic":
        rig = SyntheticRig(seed=seed, camera_model=_camera_model(magnification))
        grids = rig.grids(shape)
        with CalibrationProgress(len(grids), mode) as shown:
            cal = calibrate_station(rig, rig.camera, grids, rig.camera_model,
                                    park=rig.park_actuator, on_point=shown.update)
        _summary(cal)
        true = rig.true_calibration()
        ws = Workspace().sample(21)
        worst = max(float(mapping_error(true, cal, i, ws).max()) for i in range(len(cal.fingers)))
        typer.echo(f"largest work-frame error over the workspace: {worst * 1e6:.3f} µm")
    elif camera.startswith("replay:"):
        cal = calibrate_from_folder(camera[len("replay:"):])
        _summary(cal)
    elif source is not None:
        if station is None:
            raise InputError("--camera", camera, "needs --station mcs://HOST:PORT (or mcs2://) "
                             "to move the fingers")
        side = parse_quantity("--span", DEFAULT_SPAN if span is None else span, "length")
        if not side > 0:
            raise InputError("--span", span, "must be a positive length, e.g. '200 µm'")
        with CalibrationProgress(FINGER_COUNT, mode) as shown:
            cal = _calibrate_with_opencv(source, station, shape, side,
                                         _camera_model(magnification), shown.update)
        _summary(cal)
    else:
        raise InputError("--camera", camera, "must be synthetic, opencv:INDEX, opencv:URL or "
                         "replay:DIR")
    if not np.all(np.isfinite([f.rms_px for f in cal.fingers])):
        raise InputError("calibration", "rms_px", "is not finite")
    save_calibration(cal, output)
    typer.echo(f"wrote {path_text(output)}")


def _camera_model(magnification: float | None) -> CameraModel:
    """The camera at `--magnification` (default 5), its errors naming the flag."""
    from microdex.vision.camera_model import CameraModel

    try:
        return CameraModel(magnification=5.0 if magnification is None else magnification)
    except InputError as e:
        raise InputError("--magnification", magnification, e.rule) from None


def _opencv_source(camera: str) -> int | str | None:
    """The OpenCV source of `opencv:INDEX` (a device) or `opencv:URL` (a stream), else None."""
    if not camera.startswith("opencv:") or camera == "opencv:":
        return None
    source = camera[len("opencv:"):]
    return int(source) if source.isdigit() else source


def _calibrate_with_opencv(source: int | str, url: str, shape: tuple[int, int], span: float,
                           model: CameraModel,
                           on_point: Callable[[int, int, int], None]) -> Calibration:
    """A real camera and a real station: grids centred where the operator put the fingers."""
    from microdex.station import station_from_url
    from microdex.station.grid_calibration import calibrate_on_station
    from microdex.station.signals import active, shielded
    from microdex.vision.opencv_camera import OpenCVCamera

    with OpenCVCamera(source) as cam:
        st = station_from_url(url)
        try:
            cal = calibrate_on_station(st, cam, model, shape, span, on_point)
            signals = active()
            if signals is not None:
                signals.check()  # a signal held through the last exchange: no file
            return cal
        finally:
            with shielded():
                st.close()


DEFAULT_OUTPUT = Path("calib.json")
DEFAULT_SPAN = "200 µm"


def calibrate(
    camera: Annotated[str, typer.Option(
        "--camera", help="synthetic | opencv:INDEX | opencv:URL | replay:DIR")] = "synthetic",
    output: Annotated[Path, typer.Option(
        "-o", "--output", help="calibration file to write (JSON)")] = DEFAULT_OUTPUT,
    grid: Annotated[str, typer.Option("--grid", help="grid points per finger, NXxNY")] = "7x7",
    seed: Annotated[int, typer.Option("--seed", help="noise seed of the synthetic rig")] = 0,
    check: Annotated[Path | None, typer.Option(
        "--check", help="only read and check this calibration file")] = None,
    station: Annotated[str | None, typer.Option(
        "--station", help="stages that move the fingers for opencv:INDEX: mcs://HOST:PORT "
                          "or mcs2://HOST[:PORT]")] = None,
    span: Annotated[str | None, typer.Option(
        "--span", help="grid side around each finger's start position, opencv only; "
                       f"default {DEFAULT_SPAN}")] = None,
    magnification: Annotated[float | None, typer.Option(
        "--magnification", help="optical magnification of the camera (4.65 µm pixels), "
                                "synthetic or opencv; default 5")] = None,
    progress: Annotated[bool, typer.Option(
        "--progress", help="plain progress lines on stderr, one per finger (for logs and CI); "
                           "a terminal shows a live display without it")] = False,
) -> None:
    """Calibrate each finger against the front camera by a grid of moves, eq. (18).

    With --station, SIGINT, SIGTERM, SIGHUP: every axis stopped, no file, exit 130, 143, 129.
    """
    from microdex.station.signals import StopSignal, StopSignals

    signals = StopSignals(until_exit=True) if station is not None else nullcontext()
    try:
        with signals, one_line_errors():
            run_calibrate(camera, output, grid, seed, check, station, span, magnification,
                          progress)
    except StopSignal as sig:
        typer.echo(f"error: {sig}: every axis stopped, no calibration written", err=True)
        raise typer.Exit(sig.exit_code) from None
