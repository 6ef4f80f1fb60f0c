"""SmarAct MCS (first generation) driver over its ASCII programming interface.

Commands are ``:<NAME><channel>[,<param>]...`` terminated by LF; in synchronous mode
every command gets one reply: a value (``:P0,1234``) or ``:E<channel>,<code>`` where
code 0 is an acknowledge. Positions are in nm, speed in nm/s, acceleration in µm/s².
"""

from __future__ import annotations

import contextlib
import re
from collections.abc import Sequence

from microdex.model.parts import StageLimits
from microdex.station.base import BaseStage
from microdex.station.clock import Clock
from microdex.station.errors import MotionFault, StationError
from microdex.station.interfaces import AxisStatus, Reading
from microdex.station.transport import LineLink, Motion, Transport

STATUS_NAMES = {0: "stopped", 1: "stepping", 2: "scanning", 3: "holding", 4: "targeting",
                5: "move delay", 6: "calibrating", 7: "finding reference mark", 9: "locked"}
MOVING_CODES = {1, 2, 4, 5, 6, 7}
ERROR_NAMES = {1: "syntax error", 2: "invalid command", 3: "overflow", 4: "parse error",
               5: "too few parameters", 6: "too many parameters", 7: "invalid parameter",
               8: "wrong mode", 129: "no sensor present", 141: "command overridden",
               142: "end stop reached", 143: "wrong sensor type",
               144: "could not find reference mark", 146: "movement locked",
               147: "range limit reached", 148: "physical position unknown",
               150: "command not processable"}
HOLD_FOREVER_MS = 60000
MAX_DIGITS = 19
"""Most digits of a reply's number: the controller's values are 32- or 64-bit integers,
and a longer one (a garbled reply) would not even convert to a float."""
_NUMBER = rf"-?\d{{1,{MAX_DIGITS}}}"
_REPLY = re.compile(rf"^:([A-Z]+)({_NUMBER})((?:,{_NUMBER})*)$")


def parse_reply(reply: str) -> tuple[str, int, list[int]]:
    """Split ``:NAME<ch>,<v>...`` into (NAME, ch, [v...]); StationError when malformed."""
    m = _REPLY.match(reply.strip())
    if not m:
        raise StationError(f"MCS: malformed reply {reply[:80]!r}")
    values = [int(v) for v in m.group(3).split(",")[1:]] if m.group(3) else []
    return m.group(1), int(m.group(2)), values


def error_text(code: int) -> str:
    """Name of an MCS error code."""
    return ERROR_NAMES.get(code, f"error {code}")


class McsStage(BaseStage):
    """SmarAct MCS controller; `keepalive_command` enables the ``:K<ms>`` keep-alive."""

    VELOCITY_UNIT = 1e-9  # :SCLS takes nm/s

    def __init__(self, transport: Transport, *, channels: Sequence[int] = range(6),
                 limits: StageLimits | None = None, clock: Clock | None = None,
                 name: str = "mcs", keepalive_command: bool = False) -> None:
        super().__init__(list(channels), limits=limits, clock=clock, name=name)
        self.link = LineLink(transport)
        self.keepalive_command = keepalive_command
        try:
            self._handshake()
        except BaseException:  # a failed handshake, or a signal held through it
            self._stop_quietly()
            raise

    def _handshake(self) -> None:
        self._ack(self.link.exchange([":SCM0"], 1)[0], -1, "set synchronous mode")
        name_, n, _ = self._parse(self.link.exchange([":GNC"], 1)[0])
        if name_ != "N":
            raise self._desync(f"unexpected reply to :GNC: {name_}")
        if max(self._axes) >= n:
            raise StationError(f"{self.name}: controller has {n} channels, "
                               f"channel {max(self._axes)} requested")
        for ch in self._axes:
            self._raw_set_velocity(ch, self._vel[ch])
            self._raw_set_acceleration(ch, self._acc[ch])

    def _stop_quietly(self) -> None:
        """After a failed handshake: stop the requested channels if the controller hears
        us (it may be moving from an earlier session), then close the link."""
        with contextlib.suppress(StationError):
            self.link.urgent([f":S{ch}" for ch in self._axes], len(self._axes))
        self.link.close()

    def _desync(self, what: str) -> StationError:
        """An unexpected reply: the replies are out of step, the link is unusable."""
        message = f"{self.name}: {what}"
        self.link.fail(message)
        return StationError(message)

    def _parse(self, reply: str) -> tuple[str, int, list[int]]:
        try:
            return parse_reply(reply)
        except StationError as e:
            raise self._desync(str(e).removeprefix("MCS: ")) from None

    def _ack(self, reply: str, ch: int, what: str) -> None:
        """Check the reply ``:E<ch>,<code>`` to a command of channel `ch` (-1: a command of
        the controller, no channel): code 0 acknowledges it."""
        name, src, vals = self._parse(reply)
        if name != "E" or not vals:
            raise self._desync(f"unexpected reply {reply[:80]!r} to {what}")
        if vals[0] != 0:
            kind = MotionFault if vals[0] in (142, 146, 147, 150) else StationError
            raise kind(f"{self.name} channel {src}: {what} refused: {error_text(vals[0])} "
                       f"(code {vals[0]})")
        if src != ch:  # another command's acknowledge: the replies are out of step
            raise self._desync(f"acknowledge {reply[:80]!r} of channel {src} to {what} "
                               f"(channel {ch})")

    def _acks(self, lines: list[str], channels: list[int], what: str,
              motion: Motion = None) -> None:
        """Send the commands `lines`, of `channels` (one each), and check their replies."""
        replies = self.link.exchange(lines, len(lines), motion=motion)
        for line, ch, reply in zip(lines, channels, replies, strict=True):
            self._ack(reply, ch, f"{what} {line}")

    def _value(self, reply: str, expect: str, ch: int) -> int:
        """The value of reply ``:<expect><ch>,<value>`` to a query of channel `ch`."""
        name, src, vals = self._parse(reply)
        if name == "E" and vals and vals[0] != 0:  # an acknowledge here is out of step
            raise StationError(f"{self.name} channel {src}: {error_text(vals[0])} "
                               f"(code {vals[0]})")
        if name != expect or not vals:
            raise self._desync(f"expected :{expect}, got {reply[:80]!r}")
        if src != ch:  # another channel's reading taken for this one's
            raise self._desync(f"reply {reply[:80]!r} of channel {src} to a query of "
                               f"channel {ch}")
        return vals[0]

    # -- backend hooks ------------------------------------------------------------
    def _move_lines(self, targets: dict[int, float]) -> list[str]:
        return [f":MPA{ch},{round(p * 1e9)},{HOLD_FOREVER_MS}" for ch, p in targets.items()]

    def _read_lines(self, axes: list[int]) -> list[str]:
        return [f":{q}{ch}" for ch in axes for q in ("GP", "GS", "GPPK")]

    def _parse_read(self, axes: list[int], replies: list[str]) -> dict[int, Reading]:
        out = {}
        for i, ch in enumerate(axes):
            pos = self._value(replies[3 * i], "P", ch) * 1e-9
            code = self._value(replies[3 * i + 1], "S", ch)
            known = self._value(replies[3 * i + 2], "PPK", ch) != 0
            fault = None
            target = self._targets.get(ch)
            if code not in STATUS_NAMES:  # whether it moves is not known: stop it
                fault = f"unknown status {code} (not an MCS status code)"
            elif code == 9:
                fault = "movement locked"
            elif code == 0 and target is not None:
                # moves hold forever, so "stopped" with a target pending means the
                # controller gave up (stall, end stop, failed move)
                fault = "stopped before the target (stall, end stop, failed move or " \
                        "keep-alive expiry)"
            out[ch] = Reading(pos, AxisStatus(moving=code in MOVING_CODES, referenced=known,
                                              fault=fault, raw=code))
        return out

    def _raw_move(self, targets: dict[int, float]) -> None:
        self._acks(self._move_lines(targets), list(targets), "move", "new")

    def _raw_read(self, axes: list[int]) -> dict[int, Reading]:
        lines = self._read_lines(axes)
        return self._parse_read(axes, self.link.exchange(lines, len(lines)))

    def _raw_read_and_move(self, targets: dict[int, float], axes: list[int],
                           velocities: dict[int, float]) -> dict[int, Reading]:
        reads = self._read_lines(axes)
        moves = [f":SCLS{ch},{max(1, round(v * 1e9))}" for ch, v in velocities.items()]
        moves += self._move_lines(targets)
        replies = self.link.exchange(reads + moves, len(reads) + len(moves),
                                     motion="streamed" if moves else None)
        readings = self._parse_read(axes, replies[:len(reads)])
        for line, ch, reply in zip(moves, [*velocities, *targets], replies[len(reads):],
                                   strict=True):
            self._ack(reply, ch, f"move {line}")
        return readings

    def _raw_stop(self, axes: list[int]) -> None:
        lines = [f":S{ch}" for ch in axes]
        for line, ch, reply in zip(lines, axes, self.link.urgent(lines, len(lines)),
                                   strict=True):
            self._ack(reply, ch, f"stop {line}")

    def _raw_set_velocity(self, axis: int, velocity: float) -> None:
        self._acks([f":SCLS{axis},{round(velocity * 1e9)}"], [axis], "set speed")

    def _raw_set_acceleration(self, axis: int, acceleration: float) -> None:
        self._acks([f":SCLA{axis},{round(acceleration * 1e6)}"], [axis], "set acceleration")

    def _raw_reference(self, axis: int, backward: bool) -> None:
        """``:FRM<ch>,<direction>,<hold ms>,<auto zero>``, direction 0 forward, 1 backward
        (the guide's order; the values are assumed, docs/station.md)."""
        self._acks([f":FRM{axis},{int(backward)},{HOLD_FOREVER_MS},1"], [axis],
                   "find reference mark", "new")

    def _raw_keepalive(self, timeout: float | None) -> bool:
        if not self.keepalive_command:
            return False
        ms = max(1, round(timeout * 1e3)) if timeout else 0  # :K0 is "off"
        self._acks([f":K{ms}"], [-1], "keep-alive")
        return True

    def close(self) -> None:
        """Close the link."""
        self.link.close()
