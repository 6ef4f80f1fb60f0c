"""Calibration of the station: homographies (18)–(19), frames, grid procedure (its files:
`microdex.io.calib_file` and `microdex.io.calib_replay`).

Names are imported on first use (PEP 562), so that `microdex calibrate --help` and the CLI
start without loading OpenCV and SciPy.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from microdex.calibration.error_model import (
        MappingErrorStats,
        estimated_calibration,
        mapping_error_stats,
    )
    from microdex.calibration.frames import (
        Calibration,
        FingerCalibration,
        base_offsets,
        mapping_error,
        reached_positions,
    )
    from microdex.calibration.homography import (
        HomographyFit,
        apply_homography,
        apply_inverse_homography,
        dlt,
        fit_homography,
        invert_homography,
        reprojection_residuals,
    )
    from microdex.calibration.procedure import (
        FingerStage,
        Grid,
        TipObservations,
        calibrate_station,
        fit_finger,
        observe_grid,
        select_moving_tip,
    )
    from microdex.calibration.synthetic_rig import (
        SyntheticRig,
        Workspace,
        default_mappings,
        stage_mapping,
    )

_WHERE = {
    "Calibration": "microdex.calibration.frames",
    "FingerCalibration": "microdex.calibration.frames",
    "FingerStage": "microdex.calibration.procedure",
    "Grid": "microdex.calibration.procedure",
    "HomographyFit": "microdex.calibration.homography",
    "MappingErrorStats": "microdex.calibration.error_model",
    "SyntheticRig": "microdex.calibration.synthetic_rig",
    "TipObservations": "microdex.calibration.procedure",
    "Workspace": "microdex.calibration.synthetic_rig",
    "apply_homography": "microdex.calibration.homography",
    "apply_inverse_homography": "microdex.calibration.homography",
    "base_offsets": "microdex.calibration.frames",
    "calibrate_station": "microdex.calibration.procedure",
    "default_mappings": "microdex.calibration.synthetic_rig",
    "dlt": "microdex.calibration.homography",
    "estimated_calibration": "microdex.calibration.error_model",
    "fit_finger": "microdex.calibration.procedure",
    "fit_homography": "microdex.calibration.homography",
    "invert_homography": "microdex.calibration.homography",
    "mapping_error": "microdex.calibration.frames",
    "mapping_error_stats": "microdex.calibration.error_model",
    "observe_grid": "microdex.calibration.procedure",
    "reached_positions": "microdex.calibration.frames",
    "reprojection_residuals": "microdex.calibration.homography",
    "select_moving_tip": "microdex.calibration.procedure",
    "stage_mapping": "microdex.calibration.synthetic_rig",
}

__all__ = [
    "Calibration",
    "FingerCalibration",
    "FingerStage",
    "Grid",
    "HomographyFit",
    "MappingErrorStats",
    "SyntheticRig",
    "TipObservations",
    "Workspace",
    "apply_homography",
    "apply_inverse_homography",
    "base_offsets",
    "calibrate_station",
    "default_mappings",
    "dlt",
    "estimated_calibration",
    "fit_finger",
    "fit_homography",
    "invert_homography",
    "mapping_error",
    "mapping_error_stats",
    "observe_grid",
    "reached_positions",
    "reprojection_residuals",
    "select_moving_tip",
    "stage_mapping",
]


def __getattr__(name: str) -> Any:
    if name in _WHERE:
        value = getattr(importlib.import_module(_WHERE[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(__all__)
