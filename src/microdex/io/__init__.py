"""Files at the edge: every file format (scene TOML with units, plan, trace, calibration, run log).

Names are imported on first use (PEP 562). Scenes, plans, traces, calibrations and run logs
are read and written here; `microdex.budgets` (a leaf module) loads no pint.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from microdex._lazy import lazy_names

if TYPE_CHECKING:
    from microdex.io.calib_file import (
        calibration_from_dict,
        calibration_to_dict,
        camera_from_dict,
        load_calibration,
        save_calibration,
    )
    from microdex.io.calib_replay import calibrate_from_folder, image_name, record_folder
    from microdex.io.plans import load_plan, plan_from_json, plan_to_json, save_plan
    from microdex.io.runlog import RunLog, read_log
    from microdex.io.scene_file import load_scene, read_toml, scene_from_dict, scene_to_dict
    from microdex.io.traces import load_trace, save_trace, trace_summary
    from microdex.io.units import format_si, parse_number, parse_quantity

_WHERE = {
    "RunLog": "microdex.io.runlog",
    "calibrate_from_folder": "microdex.io.calib_replay",
    "calibration_from_dict": "microdex.io.calib_file",
    "calibration_to_dict": "microdex.io.calib_file",
    "camera_from_dict": "microdex.io.calib_file",
    "format_si": "microdex.io.units",
    "image_name": "microdex.io.calib_replay",
    "load_calibration": "microdex.io.calib_file",
    "load_plan": "microdex.io.plans",
    "load_scene": "microdex.io.scene_file",
    "load_trace": "microdex.io.traces",
    "parse_number": "microdex.io.units",
    "parse_quantity": "microdex.io.units",
    "plan_from_json": "microdex.io.plans",
    "plan_to_json": "microdex.io.plans",
    "read_log": "microdex.io.runlog",
    "read_toml": "microdex.io.scene_file",
    "record_folder": "microdex.io.calib_replay",
    "save_calibration": "microdex.io.calib_file",
    "save_plan": "microdex.io.plans",
    "save_trace": "microdex.io.traces",
    "scene_from_dict": "microdex.io.scene_file",
    "scene_to_dict": "microdex.io.scene_file",
    "trace_summary": "microdex.io.traces",
}

__all__ = [
    "RunLog",
    "calibrate_from_folder",
    "calibration_from_dict",
    "calibration_to_dict",
    "camera_from_dict",
    "format_si",
    "image_name",
    "load_calibration",
    "load_plan",
    "load_scene",
    "load_trace",
    "parse_number",
    "parse_quantity",
    "plan_from_json",
    "plan_to_json",
    "read_log",
    "read_toml",
    "record_folder",
    "save_calibration",
    "save_plan",
    "save_trace",
    "scene_from_dict",
    "scene_to_dict",
    "trace_summary",
]

__getattr__, __dir__ = lazy_names(__name__, _WHERE)
