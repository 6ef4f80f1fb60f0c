"""A Station: three fingers × two axes on stages, cameras, and a calibration."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any
from urllib.parse import SplitResult, parse_qs, urlsplit

import numpy as np

from microdex.errors import InputError
from microdex.model.parts import FINGER_COUNT, StageLimits
from microdex.station.clock import Clock
from microdex.station.errors import ConnectionLost, RequestRefused, StationError
from microdex.station.interfaces import Stage, SupportsSnap
from microdex.station.signals import deferred
from microdex.station.transport import SerialTransport, TcpTransport, Transport

AXIS_NAMES = ("x", "y")
DEFAULT_CHANNELS = (0, 1, 2, 3, 4, 5)
"""Finger 1 x, finger 1 y, finger 2 x, ... → controller channels."""
MAX_BAUD = 12_000_000
"""Fastest serial rate (baud) a station URL takes: beyond that of any USB-serial adapter
(a larger one did not even fit the port driver's integer)."""


@dataclass(frozen=True)
class AxisRef:
    """One station axis: finger index (0..2), 'x' or 'y', and where it is wired."""

    finger: int
    dim: str
    stage: Stage
    channel: int

    @property
    def label(self) -> str:
        """Human name, fingers numbered from 1: 'finger 2 y'."""
        return f"finger {self.finger + 1} {self.dim}"


class Station:
    """Three fingers × two stage axes, opaque cameras (`snap()`), optional calibration.

    `calibration` maps work-frame points to actuator coordinates through
    `work_to_actuator(finger, pts)` with finger the 0-based index and pts (N, 2) in m;
    None means actuator coordinates are the work frame.
    """

    def __init__(self, axes: Sequence[tuple[Stage, int]], *,
                 cameras: Mapping[str, SupportsSnap] | None = None,
                 calibration: Any = None, name: str = "station") -> None:
        if len(axes) != 6:
            raise StationError(f"a station needs 6 axes (3 fingers × x, y), got {len(axes)}")
        seen = set()
        refs = []
        for i, (stage, ch) in enumerate(axes):
            key = (id(stage), ch)
            if key in seen:
                raise StationError(f"{stage.name} channel {ch} is wired to two axes")
            seen.add(key)
            if ch not in stage.axes:
                raise StationError(f"{stage.name} has no channel {ch}")
            refs.append(AxisRef(i // 2, AXIS_NAMES[i % 2], stage, ch))
        self.axes: tuple[AxisRef, ...] = tuple(refs)
        self.cameras: dict[str, SupportsSnap] = dict(cameras or {})
        self.calibration = _checked(calibration)
        self.name = name

    @property
    def stages(self) -> list[Stage]:
        """Distinct stages, in wiring order."""
        out: list[Stage] = []
        for a in self.axes:
            if all(a.stage is not s for s in out):
                out.append(a.stage)
        return out

    @property
    def clock(self) -> Clock:
        """The clock of the first stage (all stages of a station share one)."""
        return self.axes[0].stage.clock

    def axis(self, finger: int, dim: str) -> AxisRef:
        """The axis of finger index `finger` (0..2), `dim` 'x' or 'y'."""
        return self.axes[2 * finger + AXIS_NAMES.index(dim)]

    def work_to_actuator(self, finger: int, pts: np.ndarray) -> np.ndarray:
        """Work-frame points (N, 2) of one finger → its actuator coordinates (N, 2)."""
        pts = np.asarray(pts, dtype=float)
        if self.calibration is None:
            return pts.copy()
        out = np.asarray(self.calibration.work_to_actuator(finger, pts), dtype=float)
        if out.shape != pts.shape:
            raise StationError(f"calibration returned shape {out.shape} for {pts.shape}")
        return out

    def move_finger_to(self, finger: int, xy_actuator: Any,
                       timeout: float | None = None) -> None:
        """Move finger index `finger`'s base to (X, Y) of its actuator frame (m) and wait.

        This makes a Station a `microdex.calibration.FingerStage` for the grid procedure.
        Both axes are checked against their soft limits before either moves.
        """
        xy = np.asarray(xy_actuator, dtype=float).reshape(2)
        ax, ay = self.axis(finger, "x"), self.axis(finger, "y")
        for a, v in ((ax, xy[0]), (ay, xy[1])):
            lo, hi = a.stage.soft_limits(a.channel)
            if not lo <= v <= hi:
                raise StationError(f"{a.label}: target {v * 1e3:.6f} mm outside soft limits "
                                   f"[{lo * 1e3:.6f}, {hi * 1e3:.6f}] mm")
        hx = ax.stage.move_to(ax.channel, float(xy[0]))
        hy = ay.stage.move_to(ay.channel, float(xy[1]))
        hx.wait(timeout)
        hy.wait(timeout)

    def stop_all(self) -> list[str]:
        """Stop every stage; returns the failures (empty when all stopped)."""
        failures = []
        for s in self.stages:
            for attempt in (1, 2):  # one retry, unless the link is gone
                try:
                    s.stop_all()
                    break
                except ConnectionLost as e:
                    failures.append(_named(s.name, e))
                    break
                except Exception as e:
                    if attempt == 2:
                        failures.append(_named(s.name, e))
        return failures

    def snap_all(self) -> dict[str, Any]:
        """One frame from every camera, by name."""
        return {name: cam.snap() for name, cam in self.cameras.items()}

    def close(self) -> None:
        """Close every stage."""
        for s in self.stages:
            s.close()

    def describe(self) -> dict[str, Any]:
        """Wiring and limits, for run logs."""
        return {
            "name": self.name,
            "axes": [{"axis": a.label, "stage": a.stage.name, "channel": a.channel,
                      "soft_limits_m": list(a.stage.soft_limits(a.channel)),
                      "velocity_m_s": a.stage.velocity(a.channel),
                      "acceleration_m_s2": a.stage.acceleration(a.channel)}
                     for a in self.axes],
            "stages": [{"name": s.name, "type": type(s).__name__,
                        "limits": vars(s.limits)} for s in self.stages],
            "cameras": sorted(self.cameras),
        }


def _checked(calibration: Any) -> Any:
    """`calibration`, refused if it calibrates another number of fingers than a station's."""
    calibrated = getattr(calibration, "fingers", None)
    if calibrated is not None and len(calibrated) != FINGER_COUNT:
        raise InputError("calibration", f"{len(calibrated)} fingers",
                         f"must calibrate the station's {FINGER_COUNT} fingers")
    return calibration


def station_from_url(url: str = "sim", *, clock: Clock | None = None,
                     channels: Sequence[int] = DEFAULT_CHANNELS,
                     limits: StageLimits | None = None, calibration: Any = None,
                     cameras: Mapping[str, SupportsSnap] | None = None, seed: int = 0,
                     timeout: float = 1.0) -> Station:
    """Build a station from "sim", "mcs://HOST:PORT", "mcs+serial://DEVICE",
    "mcs2://HOST[:PORT]" or "smaract-ctl://LOCATOR".

    "sim" is a referenced simulated station. Query options: ``?keepalive=1`` enables the
    MCS ``:K`` keep-alive command; ``mcs+serial:///dev/ttyUSB0?baud=9600`` sets the serial
    rate (default 115200); any other option, or one on a scheme without it, is refused.
    DEVICE is a path (``/dev/ttyUSB0``) or a port name (``COM3``).
    """
    from microdex.station.mcs import McsStage
    from microdex.station.mcs2 import Mcs2Stage
    from microdex.station.simulated_stage import SimStage

    _checked(calibration)  # before connecting
    chans = list(channels)
    if len(chans) != 6:
        raise RequestRefused(f"channels must list 6 channel numbers, got {chans}")
    parts = _split(url)
    scheme = parts.scheme or url
    options = _options(url, scheme, parts.query)

    def assembled(stage: Stage) -> Station:
        return Station([(stage, c) for c in chans], cameras=cameras, calibration=calibration,
                       name=url)

    stage: Stage
    if scheme == "sim":
        stage = SimStage(channels=list(range(max(chans) + 1)), clock=clock, limits=limits,
                         seed=seed, referenced=True)
    elif scheme in ("mcs", "mcs2", "mcs+serial"):
        keepalive = options.get("keepalive", "0") in ("1", "true")

        def on(transport: Transport) -> Station:  # the handshake, then the station
            if scheme != "mcs2":
                return assembled(McsStage(transport, channels=sorted(set(chans)), clock=clock,
                                          limits=limits, keepalive_command=keepalive))
            return assembled(Mcs2Stage(transport, channels=sorted(set(chans)), clock=clock,
                                       limits=limits))

        return _closed_unless_built(lambda: _link(url, parts, options, timeout), on)
    elif scheme == "smaract-ctl":
        from microdex.station.vendor import SmarActCtlStage

        return _closed_unless_built(  # the device is closed by its stage if not set up
            lambda: SmarActCtlStage(url.split("://", 1)[1], channels=sorted(set(chans)),
                                    clock=clock, limits=limits), assembled)
    else:
        raise RequestRefused(f"station URL {url!r}: use sim, mcs://HOST:PORT, "
                           f"mcs+serial://DEVICE, mcs2://HOST:PORT or smaract-ctl://LOCATOR")
    return assembled(stage)


def _closed_unless_built(open_: Callable[[], Any], build: Callable[[Any], Station]) -> Station:
    """`build(open_())`, what `open_` opened (a controller's link, a device) closed if the
    build fails or a signal comes before the station is returned: a signal once it is open
    is held (`deferred`) until the `try` that closes it."""
    with deferred() as release:
        opened = open_()
        try:
            release()
            return build(opened)
        except BaseException:
            opened.close()
            raise


def _split(url: str) -> SplitResult:
    """The parts of a station URL; a malformed one (an unclosed IPv6 bracket; for mcs:// and
    mcs2://, a port that is not 1-65535) is an InputError: bad input, not a station fault."""
    if not isinstance(url, str) or len(url) > 2000:
        raise InputError("station URL", str(url)[:40], "must be a URL string of at most 2000 "
                                                       "characters")
    try:
        parts = urlsplit(url)
        port = parts.port if parts.scheme in ("mcs", "mcs2") else None  # others: locators
    except ValueError as e:
        raise InputError("station URL", url, f"is malformed ({e}): use sim, mcs://HOST:PORT, "
                         "mcs+serial://DEVICE or mcs2://HOST:PORT") from None
    if port == 0:
        raise InputError("station URL", url, "has port 0: give the controller's port "
                                             "(1-65535)")
    return parts


URL_OPTIONS = {"mcs": ("keepalive",), "mcs+serial": ("keepalive", "baud"), "mcs2": ()}
"""The query options each controller URL takes; any other is refused, not dropped: a
safety option misspelt (`?keepAlive=1`) or given where it does not apply (the MCS2 has no
keep-alive) must not leave the operator counting on it."""


def _options(url: str, scheme: str, query: str) -> dict[str, str]:
    """The query options of a station URL (the last of a repeated one), each one its
    scheme takes (`URL_OPTIONS`), keepalive one of 1, true, 0, false; RequestRefused
    otherwise. The locators of other schemes are not looked into."""
    options = {k: v[-1] for k, v in parse_qs(query, keep_blank_values=True).items()}
    if scheme not in URL_OPTIONS:
        return options
    takes = URL_OPTIONS[scheme]
    for name in options:
        if name not in takes:
            raise RequestRefused(f"station URL {url!r}: unknown option {name!r}: {scheme}:// "
                                 f"takes {', '.join(takes) or 'none'}")
    keepalive = options.get("keepalive", "0")
    if keepalive not in ("1", "true", "0", "false"):
        raise RequestRefused(f"station URL {url!r}: keepalive={keepalive!r} must be 1, true, "
                             f"0 or false")
    return options


def _link(url: str, parts: SplitResult, options: dict[str, str], timeout: float) -> Transport:
    """The byte link of an mcs://, mcs2:// or mcs+serial:// station URL."""
    from microdex.station.mcs2 import DEFAULT_PORT

    scheme = parts.scheme
    if scheme == "mcs+serial":
        device = parts.netloc + parts.path
        if not device:
            raise RequestRefused(f"station URL {url!r} needs a device: "
                               f"mcs+serial:///dev/ttyUSB0 or mcs+serial://COM3")
        baud = options.get("baud", "115200")
        if not (baud.isascii() and baud.isdigit() and 1 <= int(baud) <= MAX_BAUD):
            raise RequestRefused(f"station URL {url!r}: baud={baud!r} must be a whole number "
                                 f"from 1 to {MAX_BAUD}")
        return SerialTransport(device, baudrate=int(baud), timeout=timeout)
    if not parts.hostname:
        raise RequestRefused(f"station URL {url!r} needs a host: {scheme}://HOST:PORT")
    port = parts.port or (DEFAULT_PORT if scheme == "mcs2" else None)
    if port is None:
        raise RequestRefused(f"station URL {url!r} needs a port: mcs://HOST:PORT")
    return TcpTransport(parts.hostname, port, timeout=timeout)


def _named(name: str, error: Exception) -> str:
    """A stage's failure, prefixed with its name unless its message already starts with it."""
    text = str(error)
    return text if text.startswith(f"{name}:") else f"{name}: {text}"
