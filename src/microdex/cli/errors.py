"""The one error → exit-code mapping of every command: one line on stderr, then

- 2: bad input — every MicrodexError but a station fault (a station's RequestRefused is
  bad input too: a URL, period, mode or trajectory refused before anything moved), and a
  file that cannot be read or written;
- 1: a station fault — a lost link, a failed move, a timeout, an unreferenced axis, a stop;
- 128 + N: signal N (the commands that move stages stop every axis first).
"""

from __future__ import annotations

import os
import stat
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from functools import wraps
from pathlib import Path
from typing import Any, NoReturn, TypeVar

import typer

from microdex.errors import InputError, MicrodexError

F = TypeVar("F", bound=Callable[..., Any])
BAD_INPUT = 2
STATION_FAULT = 1


def exit_code_of(error: BaseException) -> int:
    """1 for a station fault, 2 for bad input (see the module's docstring)."""
    from microdex.station.errors import RequestRefused, StationError

    if isinstance(error, StationError) and not isinstance(error, RequestRefused):
        return STATION_FAULT
    return BAD_INPUT


def fail(error: BaseException | str, code: int | None = None,
         signals: Any = None) -> NoReturn:
    """One line on stderr and exit `code` (by default `exit_code_of(error)`) — or, if a
    signal came meanwhile (held through a controller exchange), raise it first: the
    interruption is what to report."""
    if signals is not None:
        signals.check()
    if code is None:
        code = exit_code_of(error) if isinstance(error, BaseException) else BAD_INPUT
    typer.echo("error: " + str(error).replace("\n", "\\n"), err=True)  # one line
    raise typer.Exit(code) from None


@contextmanager
def one_line_errors() -> Iterator[None]:
    """Turn a MicrodexError, or a file that cannot be written, into one line on stderr and
    its exit code. Warnings raised meanwhile are held back: dropped before an error (the
    error line is the only line), printed after success."""
    with warnings.catch_warnings(record=True) as caught:
        try:
            yield
        except MicrodexError as e:
            fail(e)
        except OSError as e:
            if e.filename is None:  # not a file: a socket, a device; not bad input
                raise
            fail(f"{e.filename} cannot be written or read ({e.strerror or type(e).__name__})")
    for w in caught:
        typer.echo(f"warning: {w.message}", err=True)


def guarded(fn: F) -> F:
    """Decorate a command so that its MicrodexErrors become one line and their exit code."""
    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        with one_line_errors():
            return fn(*args, **kwargs)
    return wrapper  # type: ignore[return-value]


def interruptible(fn: F) -> F:
    """Decorate a command that moves nothing: SIGINT, SIGTERM or SIGHUP ends it with one
    line and 128 + N, its files not half-written (the atomic writes remove their temporary
    file; SIGTERM's default action left it and printed nothing)."""
    @wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        from microdex.station.signals import StopSignals, describe_interrupt

        with StopSignals(until_exit=True) as signals:
            try:
                return fn(*args, **kwargs)
            except KeyboardInterrupt as e:
                typer.echo(f"error: {describe_interrupt(e)}: nothing more written", err=True)
                raise typer.Exit(signals.exit_code or 130) from None
    return wrapper  # type: ignore[return-value]


def check_not_an_input(option: str, path: str | Path,
                       inputs: dict[str, str | Path | None]) -> None:
    """Refuse, before any work, an output that is one of the command's input files (by any
    name: a link, another path): `plan s.toml -o s.toml` replaced the scene with the plan.
    `inputs` maps each input's role ("scene file") to its path, or None when not given."""
    for role, given in inputs.items():
        try:
            same = given is not None and os.path.samefile(path, given)
        except OSError:  # either not there (or unreadable): not the same file
            same = False
        if same:
            raise InputError(option, str(path), f"is the {role} it reads ({given}): "
                                                "writing it would destroy it")


KERNEL_FILESYSTEMS = frozenset({
    "proc", "sysfs", "debugfs", "tracefs", "securityfs", "cgroup", "cgroup2", "configfs",
    "bpf", "pstore", "efivarfs", "fusectl", "binfmt_misc", "selinuxfs", "mqueue"})
"""Filesystems whose files are the kernel's interfaces, not storage (Linux)."""


def kernel_filesystem(path: str | Path) -> str | None:
    """The kernel filesystem ("proc", "sysfs"...) holding `path` (through links, a dangling
    one too: the file would be made where it leads), or its nearest folder that is there;
    None on any other, or where /proc/self/mountinfo is not (no Linux)."""
    real = Path(os.path.realpath(path))
    for there in (real, *real.parents):
        try:
            device = there.stat().st_dev
            break
        except OSError:
            continue
    else:
        return None
    try:
        mounts = Path("/proc/self/mountinfo").read_text(encoding="utf-8", errors="replace")
    except OSError:
        return None
    wanted = f"{os.major(device)}:{os.minor(device)}"
    for line in mounts.splitlines():  # ID PARENT MAJOR:MINOR ROOT POINT ... - TYPE ...
        fields, _, rest = line.partition(" - ")
        if fields.split()[2:3] == [wanted] and rest.split()[:1]:
            kind = rest.split()[0]
            if kind in KERNEL_FILESYSTEMS:
                return kind
    return None


def check_writable(option: str, path: str) -> None:
    """Refuse, before any work, an output path whose folder cannot be made or written, or
    that is there and no regular file (a folder; a pipe, a device or a socket, which the
    atomic write never replaces: `-o PIPE` ran the whole work first), or that is on a
    kernel filesystem (/proc/self/mem is a regular file to stat; its first write fails).
    Through links, a dangling one too: the file is made where it leads."""
    kind = kernel_filesystem(path)
    if kind is not None:
        raise InputError(option, path, f"cannot be written: it is on the kernel's {kind} "
                                       "filesystem, no file")
    try:
        mode = Path(path).stat().st_mode  # through a link: the file it names is replaced
    except OSError:
        mode = None
    if mode is not None and stat.S_ISDIR(mode):
        raise InputError(option, path, "cannot be written: it is a folder")
    if mode is not None and not stat.S_ISREG(mode):
        raise InputError(option, path, "cannot be written: it is not a regular file (a "
                                       "pipe, a device or a socket is never replaced)")
    for parent in Path(os.path.realpath(path)).parents:  # of the file a link leads to
        if parent.exists():
            if not parent.is_dir():
                raise InputError(option, path, f"cannot be written: {parent} is not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise InputError(option, path, f"cannot be written: {parent} is read-only")
            return
