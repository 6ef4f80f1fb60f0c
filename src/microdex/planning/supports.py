"""The planner's import point for support clearance; the definition is
`microdex.mechanics.supports` (one support polygon for planner, simulator and renderer)."""

from microdex.mechanics.supports import support_gaps

__all__ = ["support_gaps"]
