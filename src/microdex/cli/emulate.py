"""`microdex emulate mcs|mcs2 [--port P] [--serial] [--baud N] [--per-segment]`: a stand-in
controller.

Serves the MCS or MCS2 protocol on simulated stage physics in real time, so that the
station software, a lab's own scripts or the opt-in hardware tests can be tried without
hardware: `microdex run plan.json --station URL` with the URL it prints.
"""

from __future__ import annotations

import signal
import threading
from typing import Annotated

import typer

from microdex.errors import InputError

KindArg = Annotated[str, typer.Argument(help="mcs (first generation) or mcs2.")]
PortOpt = Annotated[int, typer.Option("--port", help="TCP port on 127.0.0.1 (0: any free).")]
SerialOpt = Annotated[bool, typer.Option(
    "--serial", help="MCS on a pseudo-terminal instead of TCP (POSIX), as over RS-232.")]
BaudOpt = Annotated[int, typer.Option(
    "--baud", help="With --serial: imitate this line speed (0: as fast as the host).")]
PerSegmentOpt = Annotated[bool, typer.Option(
    "--per-segment", help="Send each reply in its own TCP segment with Nagle's algorithm on, "
                          "as many embedded controllers do.")]
SeedOpt = Annotated[int, typer.Option("--seed", help="Seed of the stages' errors.")]
ReferencedOpt = Annotated[bool, typer.Option(
    "--referenced/--unreferenced", help="Start referenced (default: as after power-up).")]


def emulate(kind: KindArg, port: PortOpt = 0, serial: SerialOpt = False, baud: BaudOpt = 0,
            seed: SeedOpt = 0, referenced: ReferencedOpt = False,
            per_segment: PerSegmentOpt = False) -> None:
    """Serve an emulated SmarAct controller until Ctrl-C; print its station URL first."""
    from microdex.station.controller_physics import SimController
    from microdex.station.emulators import LineServer, Mcs2Emulator, McsEmulator

    if kind not in ("mcs", "mcs2"):
        raise InputError("kind", kind, "must be mcs or mcs2")
    if serial and kind != "mcs":
        raise InputError("--serial", kind, "is for the mcs (the MCS2 speaks TCP only)")
    if baud < 0 or (baud and not serial):
        raise InputError("--baud", baud, "must be positive and go with --serial")
    if per_segment and serial:
        raise InputError("--per-segment", True, "is for TCP, not with --serial")
    if not 0 <= port <= 65535:
        raise InputError("--port", port, "must be within 0..65535")
    ctrl = SimController(6, seed=seed, referenced=referenced)
    try:
        server: LineServer = (McsEmulator if kind == "mcs" else Mcs2Emulator)(
            ctrl, port=port, per_segment=per_segment)
    except OSError as e:
        raise InputError("--port", port, f"cannot be bound: {e.strerror or e}") from None
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: done.set())
    try:
        if serial:
            from microdex.station.emulators.pty_port import PtyPort

            with PtyPort(server, baud=baud or None) as pty:
                _serve(f"mcs+serial://{pty.path}", done)
        else:
            server.start()
            _serve(f"{kind}://{server.host}:{server.port}", done)
    finally:
        server.stop()


def _serve(url: str, done: threading.Event) -> None:
    typer.echo(url)
    typer.echo("six channels on simulated physics; Ctrl-C stops", err=True)
    try:
        while not done.wait(0.2):
            pass
    except KeyboardInterrupt:
        pass
