"""`microdex serve`: a local web dashboard over the public API (FastAPI + one page).

Names are imported on first use (PEP 562). `microdex serve --help` loads no FastAPI.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from microdex._lazy import lazy_names

if TYPE_CHECKING:
    from microdex.web.app import create_app

_WHERE = {
    "create_app": "microdex.web.app",
}

__all__ = ["create_app"]

__getattr__, __dir__ = lazy_names(__name__, _WHERE)
