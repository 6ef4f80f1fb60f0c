"""SmarAct MCS2 driver over its SCPI-like ASCII interface (TCP port 55551).

Set commands (``:MOVE0 1000000``) have no reply; errors go to a queue read with
``:SYST:ERR:COUN?`` / ``:SYST:ERR?``. Positions are in pm, speed in pm/s, acceleration
in pm/s². The channel state (``:CHAN<ch>:STAT?``) is a bit field.

The trajectory stream (`stream_open` … `stream_close`, `stream_abort`) follows the guide's
streaming functions (open with a trigger mode, frames of (channel, position) pairs at the
STREAM_BASE_RATE, close, abort); its ASCII spelling ``:STR:RATE``, ``:STR:OPEN``,
``:STR:FRAM``, ``:STR:CLOS``, ``:STR:ABOR``, ``:STR:STAT?`` and ``:STR:FREE?`` is assumed
(docs/station.md), as the stored references give only the C library's form.
"""

from __future__ import annotations

import contextlib
from collections.abc import Mapping, Sequence

from microdex.model.parts import StageLimits
from microdex.station.base import BaseStage
from microdex.station.clock import Clock
from microdex.station.errors import MotionFault, StationError
from microdex.station.interfaces import AxisStatus, Reading
from microdex.station.transport import LineLink, Motion, Transport

DEFAULT_PORT = 55551

ACTIVELY_MOVING = 0x0001
CLOSED_LOOP_ACTIVE = 0x0002
CALIBRATING = 0x0004
REFERENCING = 0x0008
SENSOR_PRESENT = 0x0020
IS_CALIBRATED = 0x0040
IS_REFERENCED = 0x0080
END_STOP_REACHED = 0x0100
RANGE_LIMIT_REACHED = 0x0200
FOLLOWING_LIMIT_REACHED = 0x0400
MOVEMENT_FAILED = 0x0800
POSITIONER_OVERLOAD = 0x2000
OVER_TEMPERATURE = 0x4000
AMPLIFIER_ENABLED = 0x40000

FAULT_BITS = ((MOVEMENT_FAILED, "movement failed"), (END_STOP_REACHED, "end stop reached"),
              (FOLLOWING_LIMIT_REACHED, "following limit reached"),
              (RANGE_LIMIT_REACHED, "range limit reached"),
              (POSITIONER_OVERLOAD, "positioner overload"),
              (OVER_TEMPERATURE, "over temperature"))
REF_START_DIR = 0x0001
"""Referencing option bit 0: start the search backwards (stored reference, docs/station.md)."""
REF_AUTO_ZERO = 0x0004
STREAM_STATES = (0, 1, 2)
"""`:STR:STAT?`: idle, armed (buffering), running (assumed codes, docs/station.md)."""
MAX_ERRORS = 64
"""Most errors read from the controller's queue at once (the emulator's holds 32)."""


def decode_state(state: int) -> AxisStatus:
    """AxisStatus of an MCS2 channel state word."""
    fault = next((text for bit, text in FAULT_BITS if state & bit), None)
    return AxisStatus(moving=bool(state & ACTIVELY_MOVING),
                      referenced=bool(state & IS_REFERENCED), fault=fault, raw=state)


class Mcs2Stage(BaseStage):
    """SmarAct MCS2 controller driven by host-timed absolute closed-loop moves."""

    VELOCITY_UNIT = 1e-12  # :CHAN<ch>:VEL takes pm/s

    def __init__(self, transport: Transport, *, channels: Sequence[int] = range(6),
                 limits: StageLimits | None = None, clock: Clock | None = None,
                 name: str = "mcs2") -> None:
        super().__init__(list(channels), limits=limits, clock=clock, name=name)
        self.link = LineLink(transport, eol=b"\r\n")
        try:
            self._handshake()
        except BaseException:  # a failed handshake, or a signal held through it
            self._stop_quietly()
            raise

    def _handshake(self) -> None:
        self._drain_errors()  # errors left from an earlier session are not ours
        n = self._count(self._send([], [":DEV:NOCH?"])[0], "the channel count (:DEV:NOCH?)")
        if max(self._axes) >= n:
            raise StationError(f"{self.name}: controller has {n} channels, "
                               f"channel {max(self._axes)} requested")
        sets = [f":CHAN{ch}:MMOD 0" for ch in self._axes]
        sets += [f":CHAN{ch}:VEL {round(self._vel[ch] * 1e12)}" for ch in self._axes]
        sets += [f":CHAN{ch}:ACC {round(self._acc[ch] * 1e12)}" for ch in self._axes]
        self._send(sets, [])

    def _stop_quietly(self) -> None:
        """After a failed handshake: stop the requested channels if the controller hears
        us (it may be moving from an earlier session), then close the link."""
        with contextlib.suppress(StationError):
            self.link.urgent([*(f":STOP{ch}" for ch in self._axes), ":SYST:ERR:COUN?"], 1)
        self.link.close()

    def _int(self, reply: str, what: str) -> int:
        """An integer reply; anything else means the replies are out of step (the link is
        then unusable)."""
        text = reply.strip()
        digits = text[1:] if text[:1] in ("+", "-") else text
        if not (digits.isascii() and digits.isdigit() and len(digits) <= 24):
            message = f"{self.name}: malformed reply {reply[:80]!r} for {what}, not an integer"
            self.link.fail(message)
            raise StationError(message)
        return int(text)

    def _count(self, reply: str, what: str) -> int:
        """An integer from 0 up (a count, a state word); anything else means the replies
        are out of step, as for `_int`."""
        n = self._int(reply, what)
        if n < 0:
            message = (f"{self.name}: malformed reply {reply[:80]!r} for {what}, not an "
                       f"integer from 0 up")
            self.link.fail(message)
            raise StationError(message)
        return n

    def _drain_errors(self, link: LineLink | None = None, count: int = 0
                      ) -> list[tuple[int, str]]:
        """Read the controller's error queue on `link` (by default the stage's): the `count`
        errors an error count reported, in one exchange (one deadline, however slow the
        link), or with no count one at a time until it is empty; at most `MAX_ERRORS`.
        (code, message) of each error."""
        link = link or self.link
        batch = min(max(count, 1), MAX_ERRORS)
        errors: list[tuple[int, str]] = []
        for _ in range(MAX_ERRORS):
            for reply in link.exchange([":SYST:ERR?"] * batch, batch):
                code_s, _, msg = reply.partition(",")
                code = self._int(code_s, "an error (:SYST:ERR?)")
                if code == 0:
                    return errors
                errors.append((code, msg.strip().strip('"')))
            if count or len(errors) >= MAX_ERRORS:
                break
        return errors

    def _send(self, sets: list[str], queries: list[str], *, queries_first: bool = False,
              motion: Motion = None) -> list[str]:
        """Send set commands and queries in one write; raise on any queued error."""
        lines = queries + sets if queries_first else sets + queries
        replies = self.link.exchange([*lines, ":SYST:ERR:COUN?"], len(queries) + 1,
                                     motion=motion)
        return self._check_errors(lines, replies)

    def _check_errors(self, lines: list[str], replies: list[str],
                      link: LineLink | None = None) -> list[str]:
        """Raise on the queued errors counted by the last reply (read on `link`, the one
        that counted them; by default the stage's); the other replies."""
        count = self._count(replies[-1], "the error count (:SYST:ERR:COUN?)")
        if count:
            errors = self._drain_errors(link, count)
            code, msg = errors[0] if errors else (0, "unknown error")
            kind = MotionFault if code == -200 else StationError
            raise kind(f"{self.name}: controller error {code} {msg!r} "
                       f"(after {'; '.join(lines)[:120]})")
        return replies[:-1]

    def _parse(self, axes: list[int], replies: list[str]) -> dict[int, Reading]:
        out = {}
        for i, ch in enumerate(axes):
            pos = self._int(replies[2 * i], f"the position of channel {ch}") * 1e-12
            state = self._count(replies[2 * i + 1], f"the state of channel {ch}")
            out[ch] = Reading(pos, decode_state(state))
        return out

    @staticmethod
    def _queries(axes: list[int]) -> list[str]:
        return [q for ch in axes for q in (f":CHAN{ch}:POS?", f":CHAN{ch}:STAT?")]

    # -- backend hooks ------------------------------------------------------------
    def _raw_move(self, targets: dict[int, float]) -> None:
        self._send([f":MOVE{ch} {round(p * 1e12)}" for ch, p in targets.items()], [],
                   motion="new")

    def _raw_read(self, axes: list[int]) -> dict[int, Reading]:
        return self._parse(axes, self._send([], self._queries(axes)))

    def _raw_read_and_move(self, targets: dict[int, float], axes: list[int],
                           velocities: dict[int, float]) -> dict[int, Reading]:
        moves = [f":CHAN{ch}:VEL {max(1, round(v * 1e12))}" for ch, v in velocities.items()]
        moves += [f":MOVE{ch} {round(p * 1e12)}" for ch, p in targets.items()]
        return self._parse(axes, self._send(moves, self._queries(axes), queries_first=True,
                                            motion="streamed" if moves else None))

    def _raw_stop(self, axes: list[int]) -> None:
        lines = [f":STOP{ch}" for ch in axes]
        self.link.urgent([*lines, ":SYST:ERR:COUN?"], 1,
                         after=lambda link, replies: self._check_errors(lines, replies, link))

    def _raw_set_velocity(self, axis: int, velocity: float) -> None:
        self._send([f":CHAN{axis}:VEL {round(velocity * 1e12)}"], [])

    def _raw_set_acceleration(self, axis: int, acceleration: float) -> None:
        self._send([f":CHAN{axis}:ACC {round(acceleration * 1e12)}"], [])

    def _raw_reference(self, axis: int, backward: bool) -> None:
        options = REF_AUTO_ZERO | (REF_START_DIR if backward else 0)
        self._send([f":CHAN{axis}:REF:OPT {options}", f":REF{axis}"], [], motion="new")

    # -- trajectory stream ----------------------------------------------------------
    def stream_open(self, rate: int) -> None:
        """Set the stream rate (Hz) and open a directly triggered stream (mode 0)."""
        self._send([f":STR:RATE {int(rate)}", ":STR:OPEN 0"], [], motion="streamed")

    def stream_frames(self, frames: Sequence[Mapping[int, float]]) -> None:
        """Send frames (channel → position, m) in one write; each position is checked
        against the soft limits before any is sent."""
        lines = [":STR:FRAM " + ",".join(f"{ch},{round(self._check_target(ch, p) * 1e12)}"
                                         for ch, p in sorted(f.items())) for f in frames]
        if lines:
            self._send(lines, [], motion="streamed")

    def stream_status(self, axes: Sequence[int]) -> tuple[int, int, dict[int, Reading]]:
        """(stream state: 0 idle, 1 armed, 2 running; free buffer frames; readings of
        `axes`) in one round trip."""
        chans = [self._check_axis(a) for a in axes]
        replies = self._send([], [":STR:STAT?", ":STR:FREE?", *self._queries(chans)])
        state = self._int(replies[0], "the stream state (:STR:STAT?)")
        if state not in STREAM_STATES:
            raise StationError(f"{self.name}: stream state {state} (:STR:STAT?) is not 0 "
                               f"idle, 1 armed or 2 running")
        free = self._int(replies[1], "the free stream buffer (:STR:FREE?)")
        return state, free, self._parse(chans, replies[2:])

    def stream_close(self) -> None:
        """No more frames: the stream ends after the last one."""
        self._send([":STR:CLOS"], [])

    def stream_abort(self) -> None:
        """Abort the stream (every channel stops at once) and stop every channel, in one
        write; preempts a stuck exchange. The stops go with the abort: its spelling is
        assumed (module docstring), and on a failed link this write may be the only one
        to reach the controller (the link is shut after it; a controller that takes one
        connection gives no second). An error it queues (no stream left to abort) is
        drained: the stop that follows must not report it."""
        def drain(link: LineLink, replies: list[str]) -> list[str]:
            count = self._count(replies[0], "the error count (:SYST:ERR:COUN?)")
            if count:
                self._drain_errors(link, count)
            return replies

        self.link.urgent([":STR:ABOR", *(f":STOP{ch}" for ch in self._axes),
                          ":SYST:ERR:COUN?"], 1, after=drain)

    def close(self) -> None:
        """Close the link."""
        self.link.close()
