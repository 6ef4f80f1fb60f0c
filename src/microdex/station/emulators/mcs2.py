"""Emulator of a SmarAct MCS2 SCPI-like ASCII interface over loopback TCP, with the
trajectory stream of `mcs2_stream`."""

from __future__ import annotations

import re

from microdex.station import mcs2 as bits
from microdex.station.controller_physics import ControllerRefused, SimController
from microdex.station.emulators import mcs2_stream as stream
from microdex.station.emulators.server import LineServer

LONG_FORMS = {"CHANNEL": "CHAN", "POSITION": "POS", "STATE": "STAT", "VELOCITY": "VEL",
              "ACCELERATION": "ACC", "REFERENCE": "REF", "SYSTEM": "SYST", "ERROR": "ERR",
              "COUNT": "COUN", "TARGET": "TARG", "DEVICE": "DEV", "OPTIONS": "OPT",
              "MMODE": "MMOD", "STREAM": "STR", "FRAME": "FRAM", "CLOSE": "CLOS",
              "ABORT": "ABOR"}
ERRORS = {-100: "Command error", -102: "Syntax error", -104: "Data type error",
          -108: "Parameter not allowed", -109: "Missing parameter", -113: "Undefined header",
          -200: "Execution error", -222: "Data out of range", -350: "Queue overflow",
          34: "Invalid channel index", **stream.STREAM_ERRORS}
_CHAN = re.compile(r"^:?CHAN(\d+):(.+)$")
_NUM = re.compile(r"^(MOVE|STOP|REF)(\d+)$")
_INT = re.compile(r"^[+-]?\d+$")
_PART = re.compile(r"^([A-Z]+)(\d*)(\??)$")


def _short(part: str) -> str:
    """SCPI long form → short form, keeping a channel suffix and '?': CHANNEL0 → CHAN0."""
    m = _PART.match(part)
    if not m:
        return part
    return LONG_FORMS.get(m.group(1), m.group(1)) + m.group(2) + m.group(3)


class Mcs2Emulator(LineServer):
    """Answers the MCS2 commands in docs/station.md; errors go to the SCPI error queue.

    When its host connection drops, the emulated controller stops every channel.
    """

    def __init__(self, controller: SimController | None = None, *, port: int = 0,
                 per_segment: bool = False) -> None:
        super().__init__(controller or SimController(), port=port, eol=b"\r\n",
                         per_segment=per_segment)
        self.errors: list[int] = []
        self._mmod = [0] * self.controller.n_channels
        self._ref_opt = [0] * self.controller.n_channels
        self._hold = [60000] * self.controller.n_channels
        self.stream = stream.StreamPlayer(self.controller, self._error)

    def on_disconnect(self) -> None:
        """Host link lost: stop all channels (and discard a stream)."""
        self.controller.stop_all()
        self.stream.link_lost(self.controller.clock.now())

    def _error(self, code: int) -> list[str]:
        if len(self.errors) >= 32:
            self.errors[-1] = -350
        else:
            self.errors.append(code)
        return []

    def handle(self, line: str) -> list[str]:
        """Replies to one line; ';' separates several commands."""
        out: list[str] = []
        for cmd in line.split(";"):
            if cmd.strip():
                out += self._one(cmd.strip())
        return out

    def _one(self, cmd: str) -> list[str]:
        self.controller.touch()
        head, _, arg = cmd.partition(" ")
        self.stream.poll(self.controller.clock.now(), flush=not head.upper().endswith("FRAM")
                         and not head.upper().endswith("FRAME"))
        head = ":".join(_short(p) for p in head.upper().lstrip(":").split(":"))
        arg = arg.strip()
        if head in ("*IDN?",):
            return ["SmarAct,MCS2-EMU,microdex,0.1"]
        if head == "*CLS":
            self.errors.clear()
            return []
        if head == "SYST:ERR:COUN?":
            return [str(len(self.errors))]
        if head in ("SYST:ERR?", "SYST:ERR:NEXT?"):
            if not self.errors:
                return ['0,"No error"']
            code = self.errors.pop(0)
            return [f'{code},"{ERRORS.get(code, "Error")}"']
        if head.startswith("STR:"):
            return self._stream(head[4:], arg)
        if head == "DEV:NOCH?":
            return [str(self.controller.n_channels)]
        if head == "DEV:SNUM?":
            return ["MCS2-EMU-00000"]
        m = _NUM.match(head)
        if m:
            return self._action(m.group(1), int(m.group(2)), arg)
        m = _CHAN.match(head)
        if m:
            return self._channel(int(m.group(1)), m.group(2), arg)
        return self._error(-113)

    def _stream(self, prop: str, arg: str) -> list[str]:
        """The `:STR:` commands (see `mcs2_stream`)."""
        player, now = self.stream, self.controller.clock.now()
        queries = {"STAT?": lambda: player.state, "FREE?": lambda: player.free(now),
                   "RATE?": lambda: player.rate}
        if prop in queries:
            return self._error(-108) if arg else [str(queries[prop]())]
        if prop == "FRAM":
            player.frame(now, arg)
        elif prop in ("RATE", "OPEN"):
            if prop == "RATE" and not arg:
                return self._error(-109)
            if arg and not _INT.match(arg):
                return self._error(-104)
            (player.set_rate if prop == "RATE" else player.open)(int(arg or 0))
        elif prop in ("CLOS", "ABOR"):
            if arg:
                return self._error(-108)
            (player.close if prop == "CLOS" else player.abort)(now)
        else:
            return self._error(-113)
        return []

    def _check_channel(self, ch: int) -> bool:
        return 0 <= ch < self.controller.n_channels

    def _action(self, verb: str, ch: int, arg: str) -> list[str]:
        ctrl = self.controller
        if not self._check_channel(ch):
            return self._error(34)
        if self.stream.state != stream.IDLE:
            if verb != "STOP":
                return self._error(stream.BUSY_STREAMING)
            self.stream.abort(ctrl.clock.now())  # assumed: a stop ends the stream

        try:
            if verb == "MOVE":
                if not arg:
                    return self._error(-109)
                if not _INT.match(arg):
                    return self._error(-104)
                value = int(arg) * 1e-12
                if self._mmod[ch] == 1:
                    value += ctrl.state(ch).target
                ctrl.move_to(ch, value)
            elif arg:
                return self._error(-108)
            elif verb == "STOP":
                ctrl.stop(ch)
            else:
                ctrl.reference(ch, backward=bool(self._ref_opt[ch] & bits.REF_START_DIR))
        except ControllerRefused as e:
            return self._error(-200 if e.kind == "failed" else -222)
        return []

    def _channel(self, ch: int, prop: str, arg: str) -> list[str]:
        ctrl = self.controller
        if not self._check_channel(ch):
            return self._error(34)
        if prop.endswith("?"):
            if arg:
                return self._error(-108)
            st = ctrl.state(ch)
            values = {"POS?": round(st.position * 1e12), "POS:TARG?": round(st.target * 1e12),
                      "STAT?": self._state_word(ch), "VEL?": round(ctrl.velocity(ch) * 1e12),
                      "ACC?": round(ctrl.acceleration(ch) * 1e12), "MMOD?": self._mmod[ch],
                      "REF:OPT?": self._ref_opt[ch], "HOLD?": self._hold[ch]}
            if prop not in values:
                return self._error(-113)
            return [str(values[prop])]
        if prop not in ("VEL", "ACC", "MMOD", "REF:OPT", "HOLD"):
            return self._error(-113)
        if not arg:
            return self._error(-109)
        if not _INT.match(arg):
            return self._error(-104)
        value = int(arg)
        if value < 0 or (prop == "MMOD" and value not in (0, 1)):
            return self._error(-222)
        if prop == "VEL":
            ctrl.set_velocity(ch, value * 1e-12)
        elif prop == "ACC":
            ctrl.set_acceleration(ch, value * 1e-12)
        elif prop == "MMOD":
            self._mmod[ch] = value
        elif prop == "REF:OPT":
            self._ref_opt[ch] = value
        else:
            self._hold[ch] = value
        return []

    def _state_word(self, ch: int) -> int:
        st = self.controller.state(ch)
        word = bits.SENSOR_PRESENT | bits.IS_CALIBRATED | bits.AMPLIFIER_ENABLED
        if st.moving:
            word |= bits.ACTIVELY_MOVING | bits.CLOSED_LOOP_ACTIVE
        if st.referencing:
            word |= bits.REFERENCING
        if st.referenced:
            word |= bits.IS_REFERENCED
        if st.end_stop:
            word |= bits.END_STOP_REACHED
        if st.failed:
            word |= bits.MOVEMENT_FAILED
        return word
