"""What the link's step check costs: every exchange looks, without waiting, for bytes no
command asked for before its write and after its last reply (`LineLink._check_in_step`).
Medians of a six-axis read on each emulator over loopback TCP, with the check and with it
left out, interleaved in one run (the ratio is the figure; the machine is shared).

Run: .venv/bin/python benchmarks/bench_link_step.py
"""

from __future__ import annotations

from medians import median_time

from microdex.station import Mcs2Stage, McsStage, RealClock, SimController, TcpTransport
from microdex.station.emulators import LineServer, Mcs2Emulator, McsEmulator
from microdex.station.transport import LineLink

ROUNDS = 5
READS = 400


def main() -> None:
    checked = LineLink._check_in_step
    print(f"{'emulator':9} {'read of 6 axes, checked':>24} {'unchecked':>10} {'ratio':>6}")
    for name, emulator, stage_type in (("mcs", McsEmulator, McsStage),
                                       ("mcs2", Mcs2Emulator, Mcs2Stage)):
        ctrl = SimController(6, clock=RealClock(), referenced=True, seed=1)
        server: LineServer = emulator(ctrl).start()
        stage = stage_type(TcpTransport(server.host, server.port), clock=ctrl.clock)
        with_check, without = [], []
        try:
            for _ in range(ROUNDS):
                with_check.append(median_time(lambda: stage.read(list(range(6))), READS))  # noqa: B023
                LineLink._check_in_step = lambda self, when, lines: None  # type: ignore[method-assign]
                try:
                    without.append(median_time(lambda: stage.read(list(range(6))), READS))  # noqa: B023
                finally:
                    LineLink._check_in_step = checked  # type: ignore[method-assign]
        finally:
            stage.close()
            server.stop()
        a, b = sorted(with_check)[ROUNDS // 2], sorted(without)[ROUNDS // 2]
        print(f"{name:9} {a * 1e6:22.0f}us {b * 1e6:8.0f}us {a / b:6.3f}")


if __name__ == "__main__":
    main()
