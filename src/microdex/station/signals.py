"""Stop signals for the commands that move stages: the first one stops, later ones wait.

Inside `StopSignals()` the first SIGINT, SIGTERM or SIGHUP raises `StopSignal` (a
KeyboardInterrupt, so every Ctrl-C clean-up path runs) in the main thread; every later one
is recorded and ignored, so nothing cuts short the stop of the axes or the writing of the
log. Code that must finish once started (a stop path) runs under `shielded()`: a first
signal arriving there is held and raised when the shield ends, unless an exception is
already on its way. Between opening something (a run log, a controller's link) and the
`try` whose handling closes it, `deferred()` holds a first signal until that `try` calls
its release: raised there, it finds the handling in place. A first signal that arrives
during an exchange with a controller (in module `transport`) is raised as soon as the
exchange is over (looked at again every `LINK_RETRY` s by SIGALRM, where the platform
has it and nothing else uses it): raised inside, it could drop a reply that the link
still counts on, and the stop would then wait for it in vain.
The commands exit with `exit_code(signum)`, 128 + the signal number, as a shell reports
a process ended by that signal: 130 SIGINT, 143 SIGTERM, 129 SIGHUP.
"""

from __future__ import annotations

import signal
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from types import FrameType, TracebackType
from typing import Any

from microdex.station import transport
from microdex.station.errors import ConnectionLost, StationError

HANDLED = tuple(getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP")
                if hasattr(signal, name))
"""The signals that stop a run (SIGHUP only where the platform has it)."""


LINK_RETRY = 0.5e-3
"""How often (s) a stop signal held during a controller exchange looks again."""

_LINK_FILES = frozenset({transport.__file__})
_ALARM = hasattr(signal, "setitimer") and hasattr(signal, "SIGALRM")
_FREE = object()  # SIGALRM not taken by a StopSignals


def in_link_exchange(frame: FrameType | None) -> bool:
    """Whether `frame` or a caller of it runs the link code (`microdex.station.transport`:
    `LineLink.exchange` and the transports' reads and writes)."""
    for _ in range(1000):
        if frame is None:
            return False
        if frame.f_code.co_filename in _LINK_FILES:
            return True
        frame = frame.f_back
    return False


def exit_code(signum: int) -> int:
    """The exit status of a command stopped by signal `signum`: 128 + signum."""
    return 128 + int(signum)


def signal_name(signum: int) -> str:
    """SIGTERM, SIGINT, ... (or "signal N")."""
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


class StopSignal(KeyboardInterrupt):
    """Raised in the main thread by the first stop signal inside `StopSignals`."""

    def __init__(self, signum: int) -> None:
        self.signum = int(signum)
        how = " (Ctrl-C)" if self.signum == signal.SIGINT else ""
        super().__init__(f"interrupted by {signal_name(self.signum)}{how}")

    @property
    def exit_code(self) -> int:
        """128 + the signal number."""
        return exit_code(self.signum)


def describe_interrupt(exc: BaseException) -> str:
    """The fault message of an interruption: the signal's, or Ctrl-C's for a plain one."""
    return str(exc) if isinstance(exc, StopSignal) else "interrupted (Ctrl-C)"


def describe_fault(exc: BaseException) -> str:
    """The run log's one-line fault for an exception that ended a run (any of them must
    still stop the axes): an interruption, a lost link, a station error, a file (the run
    log) that cannot be written, anything else."""
    if isinstance(exc, KeyboardInterrupt):
        return describe_interrupt(exc)
    if isinstance(exc, ConnectionLost):
        return f"lost connection: {exc}"
    if isinstance(exc, StationError):
        return str(exc)
    if isinstance(exc, OSError) and exc.filename is not None:  # the run log's disk
        return f"file error: {exc}"
    return f"unexpected {type(exc).__name__}: {exc}"


class StopSignals:
    """Context manager: handle `HANDLED` as described in the module docstring.

    `received` lists every signal caught, as (signum, time.perf_counter()); `first` is
    the signal number that stopped the command (None if none came; of signals pending
    together, Python handles the lowest number first). On leaving, the previous handlers
    come back, unless `until_exit` and a signal came: a command that is ending because of
    it then keeps ignoring signals until the process has exited, so that one sent late does
    not end it with another status. Outside the main thread (where Python cannot set
    handlers) it does nothing.
    """

    def __init__(self, signums: tuple[int, ...] = HANDLED, *, until_exit: bool = False) -> None:
        self.signums = signums
        self.until_exit = until_exit
        self.received: list[tuple[int, float]] = []
        self._previous: dict[int, Any] = {}
        self._shield_depth = 0
        self._held: int | None = None
        self._link_held: int | None = None
        self._alarm_previous: Any = _FREE
        self._raised = False
        self._outer: StopSignals | None = None
        self._closing = False  # in `__exit__`: the handlers are being restored
        self._late: list[int] = []  # signals that came then (no signal mask)

    @property
    def first(self) -> int | None:
        """The first signal received, if any."""
        return self.received[0][0] if self.received else None

    @property
    def exit_code(self) -> int | None:
        """128 + the first signal, or None when no signal came."""
        return None if self.first is None else exit_code(self.first)

    def names(self) -> list[str]:
        """The names of the signals received, in order."""
        return [signal_name(s) for s, _ in self.received]

    def check(self) -> None:
        """Raise StopSignal now for a signal that came but was not raised (held through
        the end of an exchange or a shield); the commands call it when their work is done."""
        if self.first is not None and not self._raised:
            self._raised, self._link_held, self._held = True, None, None
            self._release_alarm()
            raise StopSignal(self.first)

    def acknowledge(self) -> None:
        """Count a signal that came but was not raised as dealt with: it will not be raised
        (the caller reports its own outcome, and the command exits with `exit_code`)."""
        if self.first is not None:
            self._raised, self._link_held, self._held = True, None, None
            self._release_alarm()

    def _on_signal(self, signum: int, frame: FrameType | None) -> None:
        if self._closing:  # came as the guard ends: the restored handlers' to handle
            self._late.append(signum)
            return
        self.received.append((signum, time.perf_counter()))
        if self._raised or self._held is not None or self._link_held is not None:
            return  # a stop is under way: recorded, ignored
        if self._shield_depth:
            self._held = signum
            return
        if in_link_exchange(frame) and self._hold_for_link(signum):
            return
        self._raised = True
        raise StopSignal(signum)

    def _hold_for_link(self, signum: int) -> bool:
        """Hold `signum` until the exchange is over, if SIGALRM is free to time the look."""
        if not _ALARM or signal.getitimer(signal.ITIMER_REAL)[0] > 0 or \
                signal.getsignal(signal.SIGALRM) not in (signal.SIG_DFL, signal.SIG_IGN, None):
            return False
        self._alarm_previous = signal.signal(signal.SIGALRM, self._on_alarm)
        self._link_held = signum
        signal.setitimer(signal.ITIMER_REAL, LINK_RETRY)
        return True

    def _release_alarm(self) -> None:
        """Give SIGALRM back as it was before `_hold_for_link`."""
        if self._alarm_previous is not _FREE:
            signal.setitimer(signal.ITIMER_REAL, 0)
            signal.signal(signal.SIGALRM, self._alarm_previous)
            self._alarm_previous = _FREE

    def _on_alarm(self, signum: int, frame: FrameType | None) -> None:
        held = self._link_held
        if held is None or self._raised or self._closing:
            self._release_alarm()
            return
        if self._shield_depth:  # the shield will raise it
            self._link_held, self._held = None, held
            self._release_alarm()
            return
        if in_link_exchange(frame):
            signal.setitimer(signal.ITIMER_REAL, LINK_RETRY)
            return
        self._link_held = None
        self._raised = True
        self._release_alarm()
        raise StopSignal(held)

    def __enter__(self) -> StopSignals:
        global _active
        if threading.current_thread() is threading.main_thread():
            self._closing = False
            for s in self.signums:
                self._previous[s] = signal.signal(s, self._on_signal)
            self._outer, _active = _active, self
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        """Give the previous handlers back, every one of them whatever signal comes
        meanwhile: one that meets this guard's handler (not yet restored) is held and
        delivered to the restored handlers after the last is back; one that meets a
        restored handler that raises (Python's SIGINT handler) is raised after it too."""
        global _active
        if not self._previous:
            return
        self._closing = True
        self._release_alarm()
        restored = {s: signal.SIG_IGN if self.until_exit and self.received else handler
                    for s, handler in self._previous.items()}
        self._previous.clear()
        _active = self._outer
        raised = _set_handlers(restored)
        late, self._late = self._late, []
        for s in late:
            signal.raise_signal(s)
        if raised is not None:
            raise raised

    # -- shield --------------------------------------------------------------------------
    def _enter_shield(self) -> None:
        self._shield_depth += 1

    def _leave_shield(self, propagating: bool) -> None:
        self._shield_depth -= 1
        if self._shield_depth or self._held is None or self._raised:
            return
        self._raised = True
        if not propagating:
            raise StopSignal(self._held)


def _set_handlers(handlers: dict[int, Any]) -> BaseException | None:
    """Set every handler of `handlers` even if a signal's handler raises meanwhile (one
    set already, run by Python at its next check): the first such exception, for the
    caller to raise once all are set. A mask of the main thread would not hold the
    signal back: the kernel gives it to another thread (numpy's BLAS workers), and Python
    runs the handler in the main thread all the same."""
    caught: BaseException | None = None
    pending = list(handlers.items())
    for _ in range(4 * len(pending) + 4):  # each pass sets one, or takes one signal's raise
        if not pending:
            break
        try:
            signal.signal(*pending[0])
            pending.pop(0)
        except BaseException as e:  # raised after the restore
            caught = caught or e
    return caught


_active: StopSignals | None = None


def active() -> StopSignals | None:
    """The innermost `StopSignals` in force, if any."""
    return _active


def _end_own(guard: StopSignals) -> None:
    """End the guard a window (`shielded`, `deferred`) installed for itself: its handlers
    are restored (never left installed: it would ignore every later signal), then a signal
    it held goes to the restored handlers."""
    guard.__exit__(None, None, None)
    guard._shield_depth -= 1
    if guard.first is not None:
        signal.raise_signal(guard.first)


@contextmanager
def shielded() -> Iterator[StopSignals | None]:
    """Run the block to its end whatever stop signals arrive (see the module docstring).

    Without a `StopSignals` in force it installs one for the block (main thread only) and,
    after restoring the previous handlers, delivers a signal that came meanwhile to them.
    """
    guard = _active
    own = guard is None and threading.current_thread() is threading.main_thread()
    if own:
        guard = StopSignals().__enter__()
    if guard is None:
        yield None
        return
    guard._enter_shield()
    propagating = True
    try:
        yield guard
        propagating = False
    finally:
        if not own:
            guard._leave_shield(propagating)
        else:
            _end_own(guard)


def stop_all_shielded(stages: Any) -> str:
    """Stop every axis of `stages` (a station, or a plant on one: anything with `stop_all`)
    shielded from signals, after an exception or a signal: "; stop failed: ..." or ""."""
    with shielded():
        failures = stages.stop_all()
    return f"; stop failed: {', '.join(failures)}" if failures else ""


Release = Callable[[], None]
"""Ends a `deferred` window, raising a stop signal held over it."""


@contextmanager
def deferred() -> Iterator[Release]:
    """Hold a first stop signal from here until the release this yields is called: the
    first statement of the `try` whose handling closes what the window opened (a run log,
    a link), so that the signal is raised there and not before it. Leaving the block
    releases too: a signal held is then raised at its end, unless an exception (the
    opening failed) is on its way. Without a `StopSignals` in force it installs one until
    the release, as `shielded` does, and then delivers a signal held to the previous
    handlers, over a failed opening too (no guard would record it). In another thread
    (which signals never interrupt) it holds nothing."""
    main = threading.current_thread() is threading.main_thread()
    guard = _active if main else None
    own = guard is None and main
    if own:
        guard = StopSignals().__enter__()
    if guard is None:
        yield lambda: None
        return
    held = guard
    held._enter_shield()
    open_ = [True]

    def release(propagating: bool = False) -> None:
        if not open_:
            return
        open_.clear()
        if not own:
            held._leave_shield(propagating)
            return
        _end_own(held)

    try:
        yield release
    except BaseException:
        release(propagating=True)
        raise
    release()
