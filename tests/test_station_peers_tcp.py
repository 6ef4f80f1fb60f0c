"""A controller that sends each reply in its own TCP segment with Nagle's algorithm on
(the emulators' per-segment mode) is served at full speed: our delayed ACKs do not hold
its second segment back (TCP_QUICKACK, Linux)."""

from __future__ import annotations

import signal
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest
from station_contract import smooth_plan

from microdex.station import (
    Executor,
    Mcs2Stage,
    McsStage,
    RealClock,
    SimController,
    Station,
    TcpTransport,
    station_from_url,
)
from microdex.station import transport as transport_module
from microdex.station.base import BaseStage
from microdex.station.emulators import LineServer, Mcs2Emulator, McsEmulator

pytestmark = pytest.mark.skipif(not hasattr(socket, "TCP_QUICKACK"),
                                reason="TCP_QUICKACK is Linux-only")
AXES = list(range(6))


@contextmanager
def stage_on(kind: str, per_segment: bool) -> Iterator[BaseStage]:
    ctrl = SimController(6, clock=RealClock(), referenced=True)
    server: LineServer = (McsEmulator if kind == "mcs" else Mcs2Emulator)(
        ctrl, per_segment=per_segment).start()
    tr = TcpTransport(server.host, server.port)
    stage: BaseStage = (McsStage if kind == "mcs" else Mcs2Stage)(tr, clock=ctrl.clock)
    try:
        yield stage
    finally:
        stage.close()
        server.stop()


def read_time(stage: BaseStage) -> float:
    t0 = time.perf_counter()
    stage.read(AXES)
    return time.perf_counter() - t0


def decile(samples: list[float]) -> float:
    return statistics.quantiles(samples, n=10)[0]


@pytest.mark.parametrize("kind", ["mcs", "mcs2"])
def test_per_segment_peer_is_slow_for_a_client_with_delayed_acks(
        kind: str, monkeypatch: pytest.MonkeyPatch) -> None:
    """The emulator's mode reproduces the problem: without quick ACKs each read of six
    axes waits for a delayed ACK (40 ms minimum on Linux)."""
    monkeypatch.setattr(transport_module, "_QUICKACK", None)
    with stage_on(kind, per_segment=True) as stage:
        assert statistics.median(read_time(stage) for _ in range(7)) > 20e-3


@pytest.mark.parametrize("kind", ["mcs", "mcs2"])
def test_per_segment_peer_at_full_speed(kind: str) -> None:
    with stage_on(kind, per_segment=False) as fast, stage_on(kind, per_segment=True) as seg:
        coalesced, segmented = [], []
        for _ in range(300):  # interleaved, so a busy host slows both alike
            coalesced.append(read_time(fast))
            segmented.append(read_time(seg))
        # the 10th percentile: the link's round trip, without most of a busy host's
        # scheduling delays (a delayed ACK would be 40 ms in every sample)
        ratio = decile(segmented) / decile(coalesced)
        # a delayed ACK makes them ~60x slower; quiet hosts measure 1.1-1.2x, and a fresh
        # clone's CI once 2.14x
        assert ratio < 5.0, f"per-segment reads {ratio:.2f}x slower"
        station = Station([(seg, c) for c in AXES])
        assert Executor(station, period=0.01).prepare(*smooth_plan(0.3, 31)).t.size == 31


def test_microdex_emulate_per_segment_serves_a_10ms_period() -> None:
    cli = [sys.executable, "-c", "from microdex.cli import app; app()", "emulate", "mcs2",
           "--referenced", "--per-segment"]
    proc = subprocess.Popen(cli, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().strip()
        st = station_from_url(url)
        try:
            assert Executor(st, period=0.01).prepare(*smooth_plan(0.3, 31)).t.size == 31
        finally:
            st.close()
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
    assert proc.returncode == 0 and "Traceback" not in err, err
