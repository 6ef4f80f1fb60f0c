"""Controllers whose replies are well formed but mean nothing the host knows: every one is a
fault that stops every axis, never a reading taken at face value.

Truth: the emulated controller's own channel state; the garbling is a subclass of the
emulator that changes only the one answer.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import pytest
from station_contract import smooth_plan

from microdex.station import (
    ConnectionLost,
    ExecutionFault,
    Executor,
    ManualClock,
    Mcs2Stage,
    McsStage,
    SimController,
    Station,
    StationError,
    TcpTransport,
    read_log,
    station_from_url,
)
from microdex.station.emulators import Mcs2Emulator, McsEmulator
from microdex.station.executor import LINK_CHECK_BUDGET


class UnknownStatusMcs(McsEmulator):
    """The MCS emulator answering `:GS` of a moving channel with `code`, which the MCS's
    status table does not have."""

    def __init__(self, controller: SimController, code: int) -> None:
        super().__init__(controller)
        self.code = code

    def _status_code(self, ch: int) -> int:
        true = super()._status_code(ch)
        return self.code if true == 4 else true  # 4: targeting


@pytest.mark.parametrize("code", [8, 12, 255])
def test_an_unknown_mcs_status_of_a_moving_axis_stops_every_axis(code: int,
                                                                 tmp_path: Path) -> None:
    """It used to read as "not moving, no fault": the run completed, settled at once."""
    clock = ManualClock()
    ctrl = SimController(6, clock=clock, seed=2, referenced=True)
    with UnknownStatusMcs(ctrl, code) as emu:
        stage = McsStage(TcpTransport(emu.host, emu.port, timeout=10.0), clock=clock)
        try:
            ex = Executor(Station([(stage, c) for c in range(6)]), period=0.01,
                          log_path=tmp_path / "run.jsonl")
            with pytest.raises(ExecutionFault, match=f"unknown status {code}"):
                ex.run(*smooth_plan(0.5, 51, amplitude=50e-6))
        finally:
            stage.close()
    assert not any(ctrl.state(c).moving for c in range(6))
    assert all(any(why == "stop" for _, why in ctrl.history(c)) for c in range(6))
    records = read_log(tmp_path / "run.jsonl")
    assert records[-1]["type"] == "final" and f"unknown status {code}" in records[-1]["error"]


class SlowMcs(McsEmulator):
    """The MCS emulator taking `delay` s over every batch of commands once `slow` is set."""

    def __init__(self, controller: SimController, delay: float) -> None:
        super().__init__(controller)
        self.delay = delay
        self.slow = False

    def answer_lines(self, buf: bytes) -> tuple[list[bytes], bytes] | None:
        if self.slow:
            time.sleep(self.delay)
        return super().answer_lines(buf)


def test_a_controller_answering_slowly_is_refused_within_the_link_checks_budget() -> None:
    """Each probe of the link check is a round trip: at 0.25 s one, its 30 probes kept the
    check (and the operator) waiting 7.5 s, 27 s at 0.9 s, to refuse a 10 ms period. A
    busier host only makes the probes slower: fewer of them, never more."""
    delay = 0.25
    with SlowMcs(SimController(6, referenced=True, seed=1), delay) as emu:
        st = station_from_url(f"mcs://127.0.0.1:{emu.port}")
        try:
            emu.slow = True
            with pytest.raises(StationError, match="shorter than a control tick") as info:
                Executor(st, period=0.01).prepare(*smooth_plan(0.5, 51))
        finally:
            st.close()
    found = re.search(r"best of (\d+) probes", str(info.value))
    assert found is not None, str(info.value)
    probes = int(found.group(1))
    assert 1 <= probes <= math.floor(LINK_CHECK_BUDGET / delay) + 1, str(info.value)


class NegativeCountMcs2(Mcs2Emulator):
    """The MCS2 emulator answering the next `:SYST:ERR:COUN?` after `lie()` with -1."""

    def __init__(self, controller: SimController) -> None:
        super().__init__(controller)
        self.lying = False

    def handle(self, line: str) -> list[str]:
        replies = super().handle(line)
        if self.lying and line.upper().strip() == ":SYST:ERR:COUN?":
            self.lying = False
            return ["-1"]
        return replies


def test_a_negative_mcs2_error_count_is_out_of_step() -> None:
    """-1 errors was taken for "some": one error read, none there, and the read failed as
    "controller error 0 'unknown error'", the link kept for every later reply."""
    clock = ManualClock()
    ctrl = SimController(6, clock=clock, seed=2, referenced=True)
    with NegativeCountMcs2(ctrl) as emu:
        stage = Mcs2Stage(TcpTransport(emu.host, emu.port, timeout=10.0), clock=clock)
        try:
            emu.lying = True
            with pytest.raises(StationError, match=r"malformed reply '-1' for the error "
                                                   r"count \(:SYST:ERR:COUN\?\), not an "
                                                   r"integer from 0 up") as info:
                stage.read([0])
            assert "\n" not in str(info.value) and "unknown error" not in str(info.value)
            with pytest.raises(ConnectionLost, match="malformed reply '-1'"):
                stage.read([1])  # the link is failed
            stage.stop_all()  # confirmed on a second connection
        finally:
            stage.close()
