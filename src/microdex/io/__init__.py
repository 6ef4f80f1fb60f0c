"""Files at the edge: scene TOML files with units, parsed into SI.

Names are imported on first use (PEP 562). `microdex.io.budgets` loads no pint.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from microdex._lazy import lazy_names

if TYPE_CHECKING:
    from microdex.io.scene_file import load_scene, read_toml, scene_from_dict, scene_to_dict
    from microdex.io.units import format_si, parse_number, parse_quantity

_WHERE = {
    "format_si": "microdex.io.units",
    "load_scene": "microdex.io.scene_file",
    "parse_number": "microdex.io.units",
    "parse_quantity": "microdex.io.units",
    "read_toml": "microdex.io.scene_file",
    "scene_from_dict": "microdex.io.scene_file",
    "scene_to_dict": "microdex.io.scene_file",
}

__all__ = [
    "format_si",
    "load_scene",
    "parse_number",
    "parse_quantity",
    "read_toml",
    "scene_from_dict",
    "scene_to_dict",
]

__getattr__, __dir__ = lazy_names(__name__, _WHERE)
