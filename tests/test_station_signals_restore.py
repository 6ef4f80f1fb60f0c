"""A stop signal that arrives while `StopSignals.__exit__` gives the previous handlers back.

The restore sets one handler after another; a signal between two of them used to meet the
guard's own handler on the signals not yet restored (it raised StopSignal out of the
`__exit__`, which then left those handlers installed and the dead guard in force) or a
restored handler that raises (KeyboardInterrupt mid-restore, the same leak). Each signal
here is sent by a hook at exactly that point: `signal.signal`, on its n-th call inside the
`__exit__`, first sends the signal to this process (`os.kill`). No timing. The process
has other threads (numpy's BLAS workers), as `microdex run` has: the kernel may hand the
signal to one of them, so masking the main thread alone would not hold it back.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Iterator
from typing import Any

import pytest

from microdex.station import signals as sig

INT, TERM, HUP = signal.SIGINT, signal.SIGTERM, signal.SIGHUP


@pytest.fixture
def recorders() -> Iterator[list[int]]:
    """Previous handlers that record what reaches them (and give the test's back after)."""
    got: list[int] = []
    saved = {s: signal.getsignal(s) for s in sig.HANDLED}

    def record(signum: int, _: Any) -> None:
        got.append(signum)

    for s in sig.HANDLED:
        signal.signal(s, record)
    yield got
    for s, handler in saved.items():
        signal.signal(s, handler)


def signal_on_call(monkeypatch: pytest.MonkeyPatch, n: int, signum: int) -> None:
    """From now on `signal.signal` sends `signum` to this process on its n-th call, just
    before it sets the handler."""
    real = signal.signal
    calls = [0]

    def hooked(s: int, handler: Any) -> Any:
        calls[0] += 1
        if calls[0] == n:
            os.kill(os.getpid(), signum)
        return real(s, handler)

    monkeypatch.setattr(signal, "signal", hooked)


def check_restored(handlers: dict[int, Any]) -> None:
    assert {s: signal.getsignal(s) for s in sig.HANDLED} == handlers
    assert sig.active() is None


@pytest.mark.parametrize("n", [1, 2, 3])
def test_a_signal_during_the_restore_reaches_the_restored_handler_once(
        n: int, recorders: list[int], monkeypatch: pytest.MonkeyPatch) -> None:
    """No StopSignal out of the `__exit__`: the signal came after the guard's end, and goes
    to the handlers it gave back (n = 1, 2: the guard's own handler was still in place)."""
    before = {s: signal.getsignal(s) for s in sig.HANDLED}
    with sig.StopSignals() as guard:
        signal_on_call(monkeypatch, n, TERM)
    monkeypatch.undo()
    assert recorders == [TERM] and guard.received == []
    check_restored(before)


@pytest.mark.parametrize("n", [2, 3])
def test_a_restored_handler_that_raises_raises_after_the_whole_restore(
        n: int, recorders: list[int], monkeypatch: pytest.MonkeyPatch) -> None:
    """Python's SIGINT handler raises KeyboardInterrupt: with SIGINT restored first, a
    Ctrl-C at the second or third call used to raise there, the other handlers left the
    guard's."""
    signal.signal(INT, signal.default_int_handler)
    before = {s: signal.getsignal(s) for s in sig.HANDLED}
    with pytest.raises(KeyboardInterrupt) as info, sig.StopSignals():
        signal_on_call(monkeypatch, n, INT)
    monkeypatch.undo()
    assert type(info.value) is KeyboardInterrupt  # the restored handler's, not the guard's
    check_restored(before)


def test_a_command_ending_on_a_signal_ignores_one_during_the_restore(
        recorders: list[int], monkeypatch: pytest.MonkeyPatch) -> None:
    """`until_exit`: a command stopped by a signal keeps ignoring signals, a second one
    sent as the guard ends too."""
    with sig.StopSignals(until_exit=True) as guard:
        with pytest.raises(sig.StopSignal):
            signal.raise_signal(TERM)
        signal_on_call(monkeypatch, 2, INT)
    monkeypatch.undo()
    assert recorders == [] and guard.first == TERM
    check_restored({s: signal.SIG_IGN for s in sig.HANDLED})
