"""Imported once by the fork server of the web workers, before any worker is forked: the
modules every job needs and the unit registry, so that a fresh worker (also one replacing
a killed one) answers at once."""

from microdex.io.units import registry
from microdex.web import analysis, campaigns, scenes

__all__ = ["analysis", "campaigns", "scenes"]

registry()
