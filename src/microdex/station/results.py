"""What a run returns: per-axis tracking, timing, and how an emergency halt went."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from microdex.station.errors import StationError

if TYPE_CHECKING:
    from microdex.io.runlog import RunLog


@dataclass(frozen=True)
class AxisTracking:
    """Tracking error of one axis over the run (m): measured minus commanded."""

    axis: str
    rms: float
    max: float


@dataclass(frozen=True)
class StopRecord:
    """How an emergency halt went: fault and stop instants (clock s) and real latency (s)."""

    reason: str
    fault_time: float
    stopped_time: float
    real_latency: float
    failures: tuple[str, ...] = ()

    @property
    def latency(self) -> float:
        """Clock time from the fault to every stop command done (s)."""
        return self.stopped_time - self.fault_time


@dataclass(frozen=True)
class ExecutionResult:
    """Outcome of a run: status, per-axis tracking, timing, where the log is."""

    status: str
    tracking: tuple[AxisTracking, ...]
    ticks: int
    duration: float
    period: float
    achieved_period: float
    max_period: float
    log_path: Path | None = None
    error: str | None = None
    stop: StopRecord | None = None
    extras: dict[str, Any] = field(default_factory=dict)

    def summary(self) -> str:
        """Tracking errors in µm, one axis a line."""
        lines = [f"{self.status}: {self.ticks} ticks over {self.duration:.3f} s, period "
                 f"{self.achieved_period * 1e3:.3f} ms (max {self.max_period * 1e3:.3f} ms)"]
        lines += [f"  {a.axis}: tracking RMS {a.rms * 1e6:.3f} µm, max {a.max * 1e6:.3f} µm"
                  for a in self.tracking]
        return "\n".join(lines)


def final_fields(result: ExecutionResult, stop: StopRecord | None, signal_names: list[str]
                 ) -> dict[str, Any]:
    """The fields of the run log's final record that every executor mode writes."""
    return {"status": result.status,
            "tracking": {a.axis: {"rms_m": a.rms, "max_m": a.max} for a in result.tracking},
            "stop": None if stop is None else {"reason": stop.reason,
                                               "fault_time": stop.fault_time,
                                               "latency_s": stop.latency,
                                               "real_latency_s": stop.real_latency},
            "signals": signal_names}


class ExecutionFault(StationError):
    """A run ended by a fault, after every axis was stopped; `result` says how far it got."""

    def __init__(self, message: str, result: ExecutionResult) -> None:
        super().__init__(message)
        self.result = result


def with_log_failure(fault: str | None, log: RunLog) -> str | None:
    """The fault a run ends with, given that its log may have failed: the log's error
    raised if the run went through, added to the fault otherwise."""
    if log.error is None:
        return fault
    if fault is None:
        raise log.error  # the run went through; its log is incomplete
    return fault if str(log.error) in fault else f"{fault} (and {log.error})"
