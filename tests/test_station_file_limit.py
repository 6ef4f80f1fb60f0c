"""`microdex run` under a file-size limit (`ulimit -f`, a service's LimitFSIZE): the run log
outgrows it mid-run. The kernel then sends SIGXFSZ, whose default action would kill the
process, axes moving, the log cut short; CPython ignores it from start-up, so the write
fails (EFBIG, as a full disk gives ENOSPC) and the run must stop every axis and end in one
line naming the log. This holds that path: the limit is real, set in the child.

`microdex run` runs in its own process with the limit set (RLIMIT_FSIZE); the MCS2
emulator runs here, and its record of the commands it received tells whether the host
stopped the axes (a killed host's axes are stopped by the emulator's own reaction to the
dropped link, which records no :STOP command).
"""

from __future__ import annotations

import json
import os
import resource
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from station_contract import RecordingMcs2, smooth_plan

from microdex.station import SimController, read_log

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
RUN_LIMIT = 6_000  # bytes: the run log's header and its first ticks, not the whole run
LOOP_LIMIT = 600  # the closed loop's header, not its first frame's record (before a move)


def limited(size: int) -> Callable[[], None]:
    """What the child runs first: files may not grow beyond `size` bytes."""
    def limit() -> None:
        resource.setrlimit(resource.RLIMIT_FSIZE, (size, resource.getrlimit(
            resource.RLIMIT_FSIZE)[1]))
    return limit


@pytest.mark.skipif(not hasattr(signal, "SIGXFSZ"), reason="no file-size limit signal")
def test_a_run_log_outgrowing_the_file_size_limit_stops_every_axis(tmp_path: Path) -> None:
    t, base = smooth_plan(3.0, 301, amplitude=100e-6)
    plan = tmp_path / "plan.json"
    plan.write_text(json.dumps({"format": "microdex.plan",
                                "samples": {"t": t.tolist(), "base": base.tolist()}}))
    log = tmp_path / "run.jsonl"
    ctrl = SimController(6, referenced=True, seed=2)  # real clock, like the command
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}  # no cache file to outgrow it
    with RecordingMcs2(ctrl) as emu:
        proc = subprocess.run(
            [sys.executable, "-c", "from microdex.cli import app; app()", "run", str(plan),
             "--station", f"mcs2://127.0.0.1:{emu.port}", "--log", str(log),
             "--period", "0.2"], capture_output=True, text=True, timeout=120,
            preexec_fn=limited(RUN_LIMIT), env=env)
        stops = {line for line in emu.lines if line.startswith(":STOP")}
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert proc.stderr.count("\n") == 1 and "run.jsonl" in proc.stderr, proc.stderr
    assert "File too large" in proc.stderr, proc.stderr
    assert stops == {f":STOP{ch}" for ch in range(6)}, sorted(stops)
    assert not any(ctrl.state(ch).moving for ch in range(6))
    records = read_log(log)  # what was written stays readable
    assert records[0]["type"] == "header" and log.stat().st_size <= RUN_LIMIT
    assert any(r["type"] == "command" for r in records)  # it failed mid-run


@pytest.mark.skipif(not hasattr(signal, "SIGXFSZ"), reason="no file-size limit signal")
def test_a_closed_loop_log_outgrowing_the_limit_is_a_run_fault_in_one_line(
        tmp_path: Path) -> None:
    """The closed loop's log write failed out of the supervisor as a bare OSError (here at
    its first frame's record, before any move: no link check to pass on a loaded host):
    the stages were stopped, but the command reported bad input (exit 2), unlike `run`."""
    plan = tmp_path / "plan.json"
    made = subprocess.run([sys.executable, "-c", "from microdex.cli import app; app()",
                           "plan", str(EXAMPLES / "paper_220um.toml"), "-o", str(plan)],
                          capture_output=True, text=True, timeout=300)
    assert made.returncode == 0, made.stderr
    log = tmp_path / "run.jsonl"
    ctrl = SimController(6, referenced=True, seed=3)
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    with RecordingMcs2(ctrl) as emu:
        proc = subprocess.run(
            [sys.executable, "-c", "from microdex.cli import app; app()", "run", str(plan),
             "--closed-loop", "--station", f"mcs2://127.0.0.1:{emu.port}", "--camera",
             "twin", "--log", str(log)], capture_output=True, text=True, timeout=300,
            preexec_fn=limited(LOOP_LIMIT), env=env)
        stops = {line for line in emu.lines if line.startswith(":STOP")}
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert proc.stderr.count("\n") == 1 and "run.jsonl" in proc.stderr, proc.stderr
    assert "File too large" in proc.stderr and "all axes stopped" in proc.stderr, proc.stderr
    assert stops == {f":STOP{ch}" for ch in range(6)}, sorted(stops)
    assert not any(ctrl.state(ch).moving for ch in range(6))
