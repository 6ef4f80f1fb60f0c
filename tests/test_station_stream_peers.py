"""A misbehaving MCS2 in the middle of a trajectory stream (`microdex run --stream`): its
replies turn into a drip, a flood, silence, garbage (non-UTF-8 too), a closed link or a
line cut in half, with the controller's buffer playing on.

The setpoint loop meets these in `test_station_peers`; the stream has its own exchanges
(frames sent many to a write, a status poll every 50 ms) and its own stop (the stream
aborted, then every axis stopped). Each case must end within the budget with one line,
every axis stopped (on the emulator behind the proxy) and the log complete.
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from station_contract import smooth_plan
from test_station_peers import BUDGET, MODES, Proxy, check_complete_log, peer

from microdex.station import (
    ExecutionFault,
    Executor,
    RealClock,
    SimController,
    station_from_url,
)
from microdex.station.emulators import Mcs2Emulator


@pytest.mark.parametrize("mode", MODES)
def test_a_controller_misbehaving_mid_stream_is_stopped_in_one_line(mode: str,
                                                                    tmp_path: Path) -> None:
    with peer("mcs2") as p:
        st = station_from_url(p.url)
        fault: list[float] = []
        log = tmp_path / "run.jsonl"

        def on_tick(k: int, now: float) -> None:
            if k >= 4 and not fault:  # polls: the buffer full, the stream running
                fault.append(p.controller.clock.now())
                p.proxy.misbehave(mode)

        ex = Executor(st, mode="stream", log_path=log, on_tick=on_tick)
        try:
            with pytest.raises(ExecutionFault) as info:
                ex.run(*smooth_plan(3.0, 301, amplitude=150e-6))
            assert p.proxy.fault_time is not None
            elapsed = time.monotonic() - p.proxy.fault_time
        finally:
            st.close()
        assert elapsed < BUDGET, f"{elapsed:.2f} s"
        assert "\n" not in str(info.value)
        assert p.stops_after(fault[0]) == list(range(6))
        assert all(p.controller.physical_velocity(ch) == 0.0 for ch in range(6))
        assert not any(p.controller.state(ch).moving for ch in range(6))
        stop = info.value.result.stop
        assert stop is not None
        records = check_complete_log(log)
        aborts = [r for r in records if r.get("kind") == "stream_abort"]
        if mode == "close":  # the controller came back: the abort and stops acknowledged
            assert aborts == [] and stop.failures == ()
        else:  # written on the failed link, the stops with it, and no reply confirmed it
            words = "malformed reply" if mode == "garbage" else "stop written on the failed link"
            assert len(aborts) == 1 and words in aborts[0]["failure"], aborts


class RecordingMcs2(Mcs2Emulator):
    """The MCS2 emulator keeping every command line it received, with its time."""

    def __init__(self, controller: SimController) -> None:
        super().__init__(controller)
        self.lines: list[tuple[float, str]] = []

    def handle(self, line: str) -> list[str]:
        self.lines.append((self.controller.clock.now(), line))
        return super().handle(line)


@pytest.mark.parametrize("mode", ["silence", "garbage"])
def test_the_stops_go_out_with_the_abort_when_no_second_connection_can(
        mode: str, tmp_path: Path) -> None:
    """A controller that takes one connection only (many embedded ones do) and turns
    silent or garbled mid-stream: the stream's abort was written on the failed link, which
    it then shut, so the stops that followed went out nowhere; on a controller that does
    not know the (assumed) `:STR:ABOR`, the stream played on. The stops now go out in the
    abort's own write."""
    ctrl = SimController(6, clock=RealClock(), referenced=True, seed=4)
    server = RecordingMcs2(ctrl).start()
    proxy = Proxy(server.port)
    try:
        st = station_from_url(f"mcs2://127.0.0.1:{proxy.port}")
        fault: list[float] = []

        def on_tick(k: int, now: float) -> None:
            if k >= 4 and not fault:
                fault.append(ctrl.clock.now())
                proxy._sock.close()  # no second connection
                proxy.misbehave(mode)

        ex = Executor(st, mode="stream", log_path=tmp_path / "run.jsonl", on_tick=on_tick)
        try:
            with pytest.raises(ExecutionFault) as info:
                ex.run(*smooth_plan(3.0, 301, amplitude=150e-6))
        finally:
            st.close()
    finally:
        proxy.close()
        server.stop()
    after = {line for t, line in server.lines if t >= fault[0]}
    assert ":STR:ABOR" in after
    assert {f":STOP{ch}" for ch in range(6)} <= after, sorted(after)
    assert "\n" not in str(info.value)
    check_complete_log(tmp_path / "run.jsonl")
