"""Controllers whose replies are well formed but mean nothing the host knows: every one is a
fault that stops every axis, never a reading taken at face value.

Truth: the emulated controller's own channel state; the garbling is a subclass of the
emulator that changes only the one answer.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from station_contract import smooth_plan

from microdex.station import (
    ExecutionFault,
    Executor,
    ManualClock,
    McsStage,
    SimController,
    Station,
    TcpTransport,
    read_log,
)
from microdex.station.emulators import McsEmulator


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
