"""The MCS2 emulator's trajectory stream: a 1024-frame buffer played at the stream rate.

Semantics follow the MCS2 programmer's guide's streaming functions (SA_CTL_OpenStream,
SA_CTL_StreamFrame, SA_CTL_CloseStream, SA_CTL_AbortStream; the STREAM_BASE_RATE property;
the error codes BUFFER_UNDERFLOW 0x000c, BUFFER_OVERFLOW 0x000d, INVALID_FRAME_SIZE 0x000e,
INVALID_STREAM_HANDLE 0x0300, INVALID_STREAM_CONFIGURATION 0x0301, BUSY_STREAMING 0x0303):
a frame holds one position per streamed channel; the controller moves through the frames
at the stream rate, interpolating linearly; a stream not closed before its last frame is
played ends in a buffer underflow. Assumed, not from the guide: the ASCII spelling
(docs/station.md), the 560 Hz limit applying to any channel count, the prefill of
`PREFILL` frames after which a directly triggered stream starts, and that an underflow,
an overflow or a bad frame stops every channel.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from microdex.model.parts import StageLimits
from microdex.station.controller_physics import ControllerRefused, SimController
from microdex.station.stream import BUFFER_FRAMES, DEFAULT_RATE, MAX_RATE

PREFILL = 64
"""Frames buffered before a directly triggered stream starts (or fewer, at the close)."""

BUFFER_UNDERFLOW = 0x000C
BUFFER_OVERFLOW = 0x000D
INVALID_FRAME_SIZE = 0x000E
INVALID_STREAM_HANDLE = 0x0300
INVALID_STREAM_CONFIGURATION = 0x0301
BUSY_STREAMING = 0x0303
INVALID_CHANNEL = 34
STREAM_ERRORS = {BUFFER_UNDERFLOW: "Buffer underflow", BUFFER_OVERFLOW: "Buffer overflow",
                 INVALID_FRAME_SIZE: "Invalid frame size",
                 INVALID_STREAM_HANDLE: "Invalid stream handle",
                 INVALID_STREAM_CONFIGURATION: "Invalid stream configuration",
                 BUSY_STREAMING: "Busy streaming"}

IDLE, ARMED, RUNNING = 0, 1, 2
"""Stream states reported by `:STR:STAT?` (assumed codes)."""


def tracking_tolerance(limits: StageLimits, rate: float, quantum: float = 1e-9) -> float:
    """How far (m) a streamed channel may be from the plan at the frame time: one frame of
    travel at the speed limit (the linear interpolation between frames) plus 5 sigma of
    the positioning error and the sensor quantum."""
    return limits.velocity / rate + 5 * limits.sigma + quantum


class StreamPlayer:
    """One trajectory stream of an emulated MCS2 on `controller`; errors go to `error`."""

    def __init__(self, controller: SimController, error: Callable[[int], object]) -> None:
        self.ctrl = controller
        self.error = error
        self.rate = DEFAULT_RATE
        self.state = IDLE
        self.channels: tuple[int, ...] = ()
        self.frames: list[tuple[int, ...]] = []  # positions (pm) not yet given to physics
        self.sent = 0
        self.closed = False
        self.started_at: float | None = None
        self.events: list[tuple[float, str]] = []

    # -- timing --------------------------------------------------------------------
    def frame_time(self, i: int) -> float:
        """When frame i (0-based) is reached: one period after the previous one."""
        assert self.started_at is not None
        return self.started_at + (i + 1) / self.rate

    def played(self, now: float) -> int:
        """Frames reached by `now`."""
        if self.state != RUNNING or self.started_at is None:
            return 0
        return min(self.sent, math.floor((now - self.started_at) * self.rate + 1e-9))

    def free(self, now: float) -> int:
        """Free buffer frames."""
        return BUFFER_FRAMES - (self.sent - self.played(now))

    def poll(self, now: float, flush: bool = True) -> None:
        """Detect the end of a running stream: finished once closed, else an underflow.
        With `flush`, first hand the frames received meanwhile to the physics (in one go:
        frames come many to a write)."""
        if self.state != RUNNING or self.sent == 0 or (self.started_at is None and not flush):
            return
        if flush and self.frames:
            if self.started_at is None:  # the first frames reach the axes now
                self.started_at = now
            frames, self.frames = self.frames, []
            self._play(now, self.sent - len(frames), frames)
            if self.state != RUNNING:
                return
        if now <= self.frame_time(self.sent - 1):
            return
        if self.closed:
            self._end(now, "stream finished")
        else:
            self._fail(now, BUFFER_UNDERFLOW, "buffer underflow: every channel stopped")

    # -- commands ------------------------------------------------------------------
    def set_rate(self, value: int) -> None:
        """`:STR:RATE <Hz>` (the STREAM_BASE_RATE property)."""
        if self.state != IDLE:
            self.error(BUSY_STREAMING)
        elif not 1 <= value <= MAX_RATE:
            self.error(INVALID_STREAM_CONFIGURATION)
        else:
            self.rate = value

    def open(self, mode: int) -> None:
        """`:STR:OPEN <trigger mode>`: only the direct trigger (0) is emulated."""
        if self.state != IDLE:
            self.error(BUSY_STREAMING)
        elif mode != 0:
            self.error(INVALID_STREAM_CONFIGURATION)
        else:
            self.state, self.channels, self.frames = ARMED, (), []
            self.sent, self.closed, self.started_at = 0, False, None

    def frame(self, now: float, arg: str) -> None:
        """`:STR:FRAM ch,pos[,ch,pos...]`: one frame, the same channels ascending each time."""
        if self.state == IDLE or self.closed:
            self.error(INVALID_STREAM_HANDLE)
            return
        parts = [p.strip() for p in arg.split(",")]
        ok = len(parts) % 2 == 0 and all(p.lstrip("+-").isdigit() and len(p) < 20 for p in parts)
        if not ok:
            self._fail(now, INVALID_FRAME_SIZE, "malformed frame")
            return
        chans = tuple(int(c) for c in parts[::2])
        if not self.channels and list(chans) == sorted(set(chans)):
            self.channels = chans
        if chans != self.channels:
            self._fail(now, INVALID_FRAME_SIZE, "frame channels differ from the stream's")
            return
        if not all(0 <= c < self.ctrl.n_channels for c in chans):
            self._fail(now, INVALID_CHANNEL, "invalid channel in frame")
            return
        if self.free(now) <= 0:
            self._fail(now, BUFFER_OVERFLOW, "buffer overflow: every channel stopped")
            return
        self.frames.append(tuple(int(p) for p in parts[1::2]))
        self.sent += 1
        if self.state == ARMED and self.sent >= PREFILL:
            self.state = RUNNING  # the clock starts when the frames reach the axes

    def close(self, now: float) -> None:
        """`:STR:CLOS`: no more frames; the stream ends after the last one."""
        if self.state == IDLE or self.closed:
            self.error(INVALID_STREAM_HANDLE)
            return
        self.closed = True
        if self.state == ARMED:
            if self.sent:
                self.state = RUNNING
            else:
                self._end(now, "empty stream closed")

    def abort(self, now: float) -> None:
        """`:STR:ABOR`: stop every channel now and discard the buffer."""
        if self.state == IDLE:
            self.error(INVALID_STREAM_HANDLE)
            return
        self.ctrl.stop_all()
        self._end(now, "stream aborted: every channel stopped")

    def link_lost(self, now: float) -> None:
        """The host link dropped (the emulator has stopped every channel)."""
        if self.state != IDLE:
            self._end(now, "link lost: stream discarded")

    # -- internals -------------------------------------------------------------------
    def _play(self, now: float, first: int, frames: list[tuple[int, ...]]) -> None:
        """Hand frames to the physics (one already due is reached as soon as possible)."""
        times = [self.frame_time(first + i) for i in range(len(frames))]
        try:
            for j, ch in enumerate(self.channels):
                self.ctrl.follow(ch, times, [f[j] * 1e-12 for f in frames])
        except ControllerRefused:
            self._fail(now, INVALID_STREAM_CONFIGURATION, "frame outside the travel")

    def _end(self, now: float, why: str) -> None:
        self.state, self.frames, self.closed, self.sent = IDLE, [], False, 0
        self.events.append((now, why))

    def _fail(self, now: float, code: int, why: str) -> None:
        self.ctrl.stop_all()
        self.error(code)
        self._end(now, why)
