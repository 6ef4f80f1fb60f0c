"""Station figures: command round trip on each emulator, achieved control period,
stop latency and tracking error, in real time on loopback; "-seg" rows are the emulators'
per-segment mode (each reply its own TCP segment, Nagle on), and the last table what that
peer costs a client without TCP_QUICKACK (delayed ACKs).

Run: .venv/bin/python benchmarks/bench_station.py
"""

from __future__ import annotations

import importlib.util
import os
import threading
import time
from collections.abc import Callable

import numpy as np
from medians import median_time

from microdex.station import (
    ExecutionFault,
    Executor,
    ManualClock,
    Mcs2Stage,
    McsStage,
    RealClock,
    SerialTransport,
    SimController,
    SimStage,
    Station,
    TcpTransport,
)
from microdex.station.base import BaseStage
from microdex.station.emulators import LineServer, Mcs2Emulator, McsEmulator
from microdex.station.emulators.pty_port import PtyPort
from microdex.station.transport import Transport

PERIOD = 0.01


def plan(duration: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, duration, int(duration * 100) + 1)
    s = 0.5 * (1 - np.cos(np.pi * t / duration))
    base = np.zeros((t.size, 3, 2))
    for f in range(3):
        base[:, f, 0] = (f - 1) * 300e-6 + 100e-6 * s
        base[:, f, 1] = 50e-6 + 40e-6 * s
    return t, base


def make(kind: str) -> tuple[BaseStage, list[Callable[[], None]]]:
    """A stage of `kind` on real-clock physics, and what stops its emulator."""
    ctrl = SimController(6, clock=RealClock(), referenced=True, seed=1)
    if kind == "sim":
        return SimStage(ctrl), []
    emulator = McsEmulator if kind.startswith("mcs-") else Mcs2Emulator
    server: LineServer = emulator(ctrl, per_segment=kind.endswith("-seg"))
    if kind == "mcs-pty":  # the serial link, through a pseudo-terminal and pyserial
        port = PtyPort(server).start()
        tr: Transport = SerialTransport(port.path)
        stops = [port.stop, server.stop]
    else:
        server.start()
        tr = TcpTransport(server.host, server.port)
        stops = [server.stop]
    stage: BaseStage = (McsStage(tr, clock=ctrl.clock, keepalive_command=True)
                        if kind.startswith("mcs-") else Mcs2Stage(tr, clock=ctrl.clock))
    return stage, stops


def median_us(fn: Callable[[], object], n: int = 2000) -> float:
    return median_time(fn, n) * 1e6


def main() -> None:
    print(f"{'backend':8} {'1 query':>10} {'tick (6 rd+6 mv)':>17} {'period mean/p99/max':>22} "
          f"{'stop_all':>9} {'e-stop':>8} {'track RMS/max':>15}")
    kinds = ["sim", "mcs-tcp", "mcs-seg", "mcs2", "mcs2-seg"]
    if importlib.util.find_spec("serial") is not None:
        kinds.insert(2, "mcs-pty")
    for kind in kinds:
        stage, stops = make(kind)
        try:
            chans = list(range(6))
            one = median_us(lambda: stage.read([0]))  # noqa: B023
            targets = {c: 0.0 for c in chans}
            tick = median_us(lambda: stage.read_and_move(targets, chans))  # noqa: B023
            stop = median_us(stage.stop_all, 200)
            station = Station([(stage, c) for c in chans])
            result = Executor(station, period=PERIOD).run(*plan())
            p99 = float(result.extras["p99_period"])
            rms = max(a.rms for a in result.tracking) * 1e6
            mx = max(a.max for a in result.tracking) * 1e6
            started = threading.Event()
            ex = Executor(station, period=PERIOD,
                          on_tick=lambda k, now, ev=started: ev.set() if k == 20 else None)

            def press(ex: Executor = ex, started: threading.Event = started) -> None:
                started.wait(5.0)
                time.sleep(0.05)
                ex.emergency_stop("bench")

            th = threading.Thread(target=press)
            th.start()
            try:
                ex.run(*plan(1.0))
                estop = float("nan")
            except ExecutionFault as e:
                assert e.result.stop is not None
                estop = e.result.stop.real_latency * 1e3
            th.join()
            print(f"{kind:8} {one:8.0f}us {tick:15.0f}us "
                  f"{result.achieved_period * 1e3:7.3f}/{p99 * 1e3:.2f}/"
                  f"{result.max_period * 1e3:.1f} ms "
                  f"{stop:7.0f}us {estop:6.3f}ms {rms:6.2f}/{mx:.2f} um")
        finally:
            stage.close()
            for stop_emulator in stops:
                stop_emulator()
    print("tick = one control-period exchange (read 6 axes + send 6 setpoints); "
          "e-stop = real time from emergency_stop() to every stop command acknowledged")
    print(f"host load average: {os.getloadavg()[0]:.2f} (period outliers are OS scheduling)")


def delayed_acks() -> None:
    """Six-axis reads of a per-segment peer with and without TCP_QUICKACK."""
    from microdex.station import transport

    if transport._QUICKACK is None:
        print("per-segment peers: this platform has no TCP_QUICKACK")
        return
    print(f"{'read of 6 axes':16} {'coalesced':>10} {'per-segment':>12} {'no quick ACK':>13}")
    for kind in ("mcs-tcp", "mcs2"):
        row = []
        for variant in ("", "-seg", "-seg-noack"):
            saved = transport._QUICKACK
            if variant.endswith("noack"):
                transport._QUICKACK = None
            stage, stops = make(kind + ("-seg" if variant else ""))
            try:
                row.append(median_us(lambda: stage.read(list(range(6))),  # noqa: B023
                                     50 if variant.endswith("noack") else 2000))
            finally:
                transport._QUICKACK = saved
                stage.close()
                for stop_emulator in stops:
                    stop_emulator()
        print(f"{kind:16} {row[0]:8.0f}us {row[1]:10.0f}us {row[2]:11.0f}us  "
              f"(per-segment / coalesced: {row[1] / row[0]:.2f})")


def paper_tracking() -> None:
    """Tracking of the planner's paper_220 plan on the simulated station (manual clock)."""
    try:
        from pathlib import Path

        from microdex.io import load_scene
        from microdex.planning import plan as make_plan
    except ImportError:
        print("paper_220: no planner")
        return
    from microdex.model.parts import StageLimits
    from microdex.station import station_from_url

    scene = load_scene(Path(__file__).resolve().parent.parent / "examples" / "paper_220um.toml")
    p = make_plan(scene)
    print(f"paper_220 plan ({p.samples.t[-1]:.2f} s, axes up to 1 mm/s), simulated station, "
          f"worst axis tracking RMS / max:")
    for mode in ("feedforward", "position"):
        for rep in (1.5e-6, 0.0):
            limits = StageLimits(repeatability=rep)
            st = station_from_url("sim", clock=ManualClock(), limits=limits)
            r = Executor(st, mode=mode, following_error=1.0).run(p)
            print(f"  {mode:11} repeatability {rep * 1e6:3.1f} um "
                  f"(sigma {limits.sigma * 1e6:.3f} um): "
                  f"{max(a.rms for a in r.tracking) * 1e6:6.2f} / "
                  f"{max(a.max for a in r.tracking) * 1e6:6.2f} um")


def serial_traffic() -> None:
    """Bytes per control tick on the MCS serial link, and the shortest period a baud rate
    allows (8N1: 10 bits a byte; the busier direction decides)."""
    if importlib.util.find_spec("serial") is None:
        return
    ctrl = SimController(6, clock=ManualClock(), referenced=True, seed=1)
    server = McsEmulator(ctrl)
    with PtyPort(server) as port:
        stage = McsStage(SerialTransport(port.path), clock=ctrl.clock, keepalive_command=True)
        station = Station([(stage, c) for c in range(6)])
        t, base = plan()
        Executor(station, period=PERIOD).run(t[:2], base[:2])  # pre-position only
        sent, heard = port.bytes_in, port.bytes_out
        r = Executor(station, period=PERIOD, preposition=False).run(t, base)
        stage.close()
    server.stop()
    up, down = (port.bytes_in - sent) / r.ticks, (port.bytes_out - heard) / r.ticks
    periods = ", ".join(f"{baud} baud {max(up, down) * 10 / baud * 1e3:.1f} ms"
                        for baud in (9600, 115200, 921600))
    print(f"MCS serial link: {up:.0f} bytes to the controller and {down:.0f} back per tick "
          f"(6 reads, 6 setpoints, the half-period read); shortest period: {periods}")


if __name__ == "__main__":
    main()
    delayed_acks()
    serial_traffic()
    paper_tracking()
