"""Errors of the station layer: each reaches the user as one line."""

from __future__ import annotations

from microdex.errors import MicrodexError


class StationError(MicrodexError):
    """A station fault: lost connection, refused or failed move, timeout, emergency stop."""


class RequestRefused(StationError):
    """What was asked cannot be done on this station (its URL, the control period, the
    streaming mode, the trajectory), refused before anything moved: bad input (exit 2)."""


class ConnectionLost(StationError):
    """The link to a controller is gone (closed, reset or silent past its timeout) or no
    longer to be trusted (its replies out of step)."""


class LimitViolation(StationError):
    """A move refused before any motion: beyond a soft limit, the travel or a rate limit."""


class MotionFault(StationError):
    """A move that the controller refused or did not complete (stall, end stop, failure)."""


class TrajectoryError(RequestRefused, ValueError):
    """A trajectory that fails validation; names finger, axis, sample time and value."""


class BackendUnavailable(StationError):
    """An optional backend whose library is not installed."""
