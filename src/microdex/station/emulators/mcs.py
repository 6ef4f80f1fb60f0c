"""Emulator of a SmarAct MCS (first generation) ASCII interface over loopback TCP."""

from __future__ import annotations

import re

from microdex.station.controller_physics import ControllerRefused, SimController
from microdex.station.emulators.server import LineServer

_CMD = re.compile(r"^:([A-Z]+)(.*)$")
_INT = re.compile(r"^-?\d+$")

SYNTAX, INVALID_COMMAND, TOO_FEW, TOO_MANY, INVALID_PARAMETER = 1, 2, 5, 6, 7
NOT_PROCESSABLE = 150

# command name -> number of integer parameters (channel included)
ARITY = {"SCM": 1, "GNC": 0, "GP": 1, "GS": 1, "GPPK": 1, "MPA": 3, "MPR": 3, "S": 1,
         "SCLS": 2, "GCLS": 1, "SCLA": 2, "GCLA": 1, "FRM": 4, "K": 1}


class McsEmulator(LineServer):
    """Answers the MCS ASCII commands listed in `ARITY` as the controller does.

    Synchronous mode: every command gets one reply, ``:E<ch>,0`` acknowledging set
    commands and ``:E<ch>,<code>`` for errors (channel -1 for system-level errors).
    As on the controller, characters between a line feed and a colon are ignored.
    """

    def __init__(self, controller: SimController | None = None, *, port: int = 0,
                 per_segment: bool = False) -> None:
        super().__init__(controller or SimController(), port=port, eol=b"\n",
                         per_segment=per_segment)
        self._targets: dict[int, int] = {}

    def handle(self, line: str) -> list[str]:
        """Reply to one command line."""
        ctrl = self.controller
        colon = line.find(":")
        if colon < 0 or line == ":":
            return []  # text outside a command (and empty commands) is ignored
        m = _CMD.match(line[colon:])
        if not m:
            return [f":E-1,{SYNTAX}"]
        name, rest = m.group(1), m.group(2)
        if name not in ARITY:
            return [f":E-1,{INVALID_COMMAND}"]
        params = [p.strip() for p in rest.split(",")] if rest.strip() else []
        if not all(_INT.match(p) for p in params):
            return [f":E-1,{SYNTAX}"]
        args = [int(p) for p in params]
        if len(args) < ARITY[name]:
            return [f":E-1,{TOO_FEW}"]
        if len(args) > ARITY[name]:
            return [f":E-1,{TOO_MANY}"]
        ctrl.touch()
        if name == "GNC":
            return [f":N{ctrl.n_channels}"]
        if name == "SCM":
            return [":E-1,0" if args[0] in (0, 1) else f":E-1,{INVALID_PARAMETER}"]
        if name == "K":
            if args[0] < 0:
                return [f":E-1,{INVALID_PARAMETER}"]
            ctrl.set_keepalive(args[0] / 1e3 if args[0] else None)
            return [":E-1,0"]
        ch = args[0]
        if not 0 <= ch < ctrl.n_channels:
            return [f":E-1,{INVALID_PARAMETER}"]
        try:
            return [self._channel_command(name, ch, args[1:])]
        except ControllerRefused as e:
            code = NOT_PROCESSABLE if e.kind == "failed" else INVALID_PARAMETER
            return [f":E{ch},{code}"]

    def _channel_command(self, name: str, ch: int, args: list[int]) -> str:
        ctrl = self.controller
        if name == "GP":
            return f":P{ch},{round(ctrl.position(ch) * 1e9)}"
        if name == "GS":
            return f":S{ch},{self._status_code(ch)}"
        if name == "GPPK":
            return f":PPK{ch},{int(ctrl.state(ch).referenced)}"
        if name == "GCLS":
            return f":CLS{ch},{round(ctrl.velocity(ch) * 1e9)}"
        if name == "GCLA":
            return f":CLA{ch},{round(ctrl.acceleration(ch) * 1e6)}"
        if name in ("MPA", "MPR"):
            target = args[0] if name == "MPA" else round(ctrl.state(ch).target * 1e9) + args[0]
            if args[1] < 0:
                return f":E{ch},{INVALID_PARAMETER}"
            ctrl.move_to(ch, target * 1e-9)
        elif name == "S":
            ctrl.stop(ch)
        elif name == "SCLS":
            if args[0] < 0:
                return f":E{ch},{INVALID_PARAMETER}"
            ctrl.set_velocity(ch, args[0] * 1e-9)
        elif name == "SCLA":
            if args[0] < 0:
                return f":E{ch},{INVALID_PARAMETER}"
            ctrl.set_acceleration(ch, args[0] * 1e-6)
        elif name == "FRM":
            if args[0] not in (0, 1, 2) or args[2] not in (0, 1):
                return f":E{ch},{INVALID_PARAMETER}"
            ctrl.reference(ch, backward=args[0] == 1)
        return f":E{ch},0"

    def _status_code(self, ch: int) -> int:
        st = self.controller.state(ch)
        if st.referencing:
            return 7
        if st.moving:
            return 4
        return 3 if st.holding else 0
