"""A hang-up: the operator's terminal closes (an SSH session drops) mid-run. The kernel
sends SIGHUP, and every write to the terminal fails from then on (EIO). The run must stop
every axis and complete its log as for any SIGHUP, and exit 129 although it cannot say
so: its one line has nowhere to go, and a failed write must not turn the status into 1.

`microdex run` runs in its own process on a pseudo-terminal, which the test closes; the
MCS2 emulator runs here and keeps the commands it received.
"""

from __future__ import annotations

import json
import os
import pty
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from station_contract import RecordingMcs2, smooth_plan

from microdex.station import SimController, read_log


@pytest.mark.skipif(not hasattr(signal, "SIGHUP"), reason="no hang-up signal")
def test_a_hang_up_with_the_terminal_gone_stops_every_axis_and_exits_129(
        tmp_path: Path) -> None:
    t, base = smooth_plan(6.0, 601, amplitude=100e-6)
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"format": "microdex.plan",
                                "samples": {"t": t.tolist(), "base": base.tolist()}}))
    log = tmp_path / "run.jsonl"
    ctrl = SimController(6, referenced=True, seed=2)
    with RecordingMcs2(ctrl) as emu:
        master, slave = pty.openpty()
        proc = subprocess.Popen(
            [sys.executable, "-c", "from microdex.cli import app; app()", "run", str(plan),
             "--station", f"mcs2://127.0.0.1:{emu.port}", "--log", str(log), "--period",
             "0.2"], stdin=slave, stdout=slave, stderr=slave, start_new_session=True)
        os.close(slave)
        try:
            deadline = time.monotonic() + 120.0
            while '"kind": "start"' not in (log.read_text() if log.exists() else ""):
                assert time.monotonic() < deadline and proc.poll() is None, "never started"
                time.sleep(0.01)
            os.close(master)  # the terminal is gone: every write to it fails
            os.kill(proc.pid, signal.SIGHUP)
            code = proc.wait(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        stops = {line for line in emu.lines if line.startswith(":STOP")}
    assert code == 129
    assert stops == {f":STOP{ch}" for ch in range(6)}, sorted(stops)
    assert not any(ctrl.state(ch).moving for ch in range(6))
    records = read_log(log)
    assert records[-1]["type"] == "final" and "SIGHUP" in records[-1]["error"]
