"""Byte-stream links to controllers: TCP (stdlib) and serial (pyserial, optional).

Every exchange has one deadline (`timeout` from its start, however many reply lines it
reads and however the bytes trickle in) and every line a bounded length, so a silent,
dripping or flooding peer ends in `ConnectionLost` within about `timeout`; one that sends
a line more than asked fails the link at once, before its replies are read one line late.
`LineLink.urgent` sends stop commands even while another thread is stuck in an exchange:
it writes them on the stuck link, aborts it, and confirms them on a second connection;
after it the link refuses streamed setpoints until an explicit move.
"""

from __future__ import annotations

import contextlib
import select
import socket
import threading
import time
from collections.abc import Callable
from typing import Any, Literal, Protocol

from microdex.station.errors import BackendUnavailable, ConnectionLost, StationError

MAX_LINE = 4096
"""Longest reply line (bytes) accepted; a longer one means a babbling or wrong peer."""
STOP_GRACE = 0.2
"""How long (s) an urgent stop waits for an exchange in another thread before preempting."""
CONFIRM_TIMEOUT = 0.5
"""Per-line deadline (s, at most the link's own) of a stop's second connection: a
controller acknowledges a stop in milliseconds, and the stop was already written."""
_QUICKACK = getattr(socket, "TCP_QUICKACK", None)  # Linux
Motion = Literal["streamed", "new"] | None
"""what an exchange's lines do: stream a setpoint, start an explicit move, or neither"""
After = Callable[["LineLink", list[str]], list[str]]
"""what `LineLink.urgent` does with a stop's replies, on the link that returned them"""


class Transport(Protocol):
    """A line-oriented byte stream."""

    name: str
    timeout: float

    def write(self, data: bytes) -> None:
        """Send bytes."""
        ...

    def readline(self, deadline: float | None = None) -> bytes:
        """One line without its terminator; ConnectionLost when it is not complete by
        `deadline` (time.monotonic(); default `timeout` from now), too long, or the link
        ends."""
        ...

    def unread(self) -> bytes:
        """Bytes received and not yet read as a line, looking (without waiting) for more
        that have arrived: b"" when there are none."""
        ...

    def abort(self) -> None:
        """Make a `readline` blocked in another thread raise ConnectionLost now."""
        ...

    def reopen(self, timeout: float) -> Transport:
        """A second, independent link to the same peer."""
        ...

    def close(self) -> None:
        """Close the link."""
        ...


class LineBuffer:
    """Received bytes split into lines in linear time, each at most `limit` bytes."""

    def __init__(self, name: str, limit: int = MAX_LINE) -> None:
        self.name = name
        self.limit = limit
        self._buf = bytearray()
        self._scanned = 0  # bytes known to hold no LF

    def feed(self, data: bytes) -> None:
        """Append received bytes."""
        self._buf += data

    def held(self) -> bytes:
        """The bytes received and not yet popped."""
        return bytes(self._buf)

    def pop(self) -> bytes | None:
        """The next complete line without CR/LF, or None; ConnectionLost when too long."""
        i = self._buf.find(b"\n", self._scanned)
        if i < 0:
            self._scanned = len(self._buf)
            if self._scanned > self.limit:
                raise ConnectionLost(f"{self.name}: reply line longer than {self.limit} bytes "
                                     f"(a babbling or wrong peer)")
            return None
        if i > self.limit:
            raise ConnectionLost(f"{self.name}: reply line longer than {self.limit} bytes "
                                 f"(a babbling or wrong peer)")
        line = bytes(self._buf[:i])
        del self._buf[:i + 1]
        self._scanned = 0
        return line.rstrip(b"\r")


class TcpTransport:
    """TCP client; replies end with LF (a CR before it is dropped).

    Nagle is off for our commands, and on Linux TCP_QUICKACK is re-armed around every
    receive, so a controller that sends each reply in its own segment with Nagle on is
    not held back by our delayed ACKs.
    """

    def __init__(self, host: str, port: int, *, timeout: float = 1.0) -> None:
        self.name = f"tcp://{host}:{port}"
        self.host, self.port, self.timeout = host, port, timeout
        try:
            self._sock = socket.create_connection((host, port), timeout=timeout)
        except OSError as e:
            raise ConnectionLost(f"cannot connect to {self.name}: {e}") from None
        self._sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._quickack()
        self._lines = LineBuffer(self.name)
        self._aborted = False

    def _quickack(self) -> None:
        if _QUICKACK is not None:
            with contextlib.suppress(OSError):
                self._sock.setsockopt(socket.IPPROTO_TCP, _QUICKACK, 1)

    def write(self, data: bytes) -> None:
        """Send bytes (within `timeout`)."""
        try:
            self._sock.settimeout(self.timeout)
            self._sock.sendall(data)
        except OSError as e:
            raise ConnectionLost(f"{self.name}: send failed: {e}") from None
        self._quickack()  # sending re-enters delayed-ACK mode: leave it before the replies

    def readline(self, deadline: float | None = None) -> bytes:
        """One line without CR/LF, complete by `deadline` (default: `timeout` from now)."""
        deadline = time.monotonic() + self.timeout if deadline is None else deadline
        for _ in range(1 + 16 * MAX_LINE):  # each pass receives >= 1 byte or raises
            line = self._lines.pop()
            if line is not None:
                return line
            left = deadline - time.monotonic()
            if left <= 0:
                break
            try:
                self._sock.settimeout(left)
                chunk = self._sock.recv(65536)
            except TimeoutError:
                break
            except OSError as e:
                raise ConnectionLost(f"{self.name}: receive failed: {e}") from None
            if self._aborted:
                raise ConnectionLost(f"{self.name}: link aborted for an emergency stop")
            if not chunk:
                raise ConnectionLost(f"{self.name}: connection closed by the controller")
            self._quickack()
            self._lines.feed(chunk)
        raise ConnectionLost(f"{self.name}: no complete reply line within {self.timeout} s")

    def unread(self) -> bytes:
        """Bytes received and not yet read as a line, with those waiting in the socket."""
        try:
            if select.select([self._sock], [], [], 0)[0]:  # one look: a flood is no loop
                self._lines.feed(self._sock.recv(65536))
        except (OSError, ValueError):  # a closed or aborted socket: nothing to look at
            pass
        return self._lines.held()

    def abort(self) -> None:
        """Shut the socket down: a blocked receive returns at once."""
        self._aborted = True
        with contextlib.suppress(OSError):
            self._sock.shutdown(socket.SHUT_RDWR)

    def reopen(self, timeout: float) -> TcpTransport:
        """A second TCP connection to the same controller."""
        return TcpTransport(self.host, self.port, timeout=timeout)

    def close(self) -> None:
        """Close the socket."""
        with contextlib.suppress(OSError):
            self._sock.close()


SERIAL_POLL = 0.02
"""Longest single wait (s) of a serial read, so a line's deadline is kept to that."""
SERIAL_QUIET = 0.05
"""Silence (s) that ends the draining of a reopened serial port (several replies long at
9600 baud, whose bytes are 1 ms apart)."""


class SerialTransport:
    """Serial port link (RS-232/USB); needs pyserial, imported only here."""

    def __init__(self, port: str, *, baudrate: int = 115200, timeout: float = 1.0) -> None:
        try:
            import serial
        except ImportError:
            raise BackendUnavailable("serial links need pyserial: pip install pyserial") from None
        self.name = f"serial://{port}"
        self.device, self.baudrate, self.timeout = port, baudrate, timeout
        try:
            self._port: Any = serial.Serial(port, baudrate=baudrate, timeout=SERIAL_POLL,
                                            write_timeout=timeout)
        except (serial.SerialException, ValueError, OSError) as e:
            raise ConnectionLost(f"cannot open {self.name}: {e}") from None
        self._lines = LineBuffer(self.name)
        self._aborted = False

    def write(self, data: bytes) -> None:
        """Send bytes."""
        try:
            self._port.write(data)
        except Exception as e:
            raise ConnectionLost(f"{self.name}: write failed: {e}") from None

    def readline(self, deadline: float | None = None) -> bytes:
        """One line without CR/LF, complete by `deadline` (default: `timeout` from now)."""
        deadline = time.monotonic() + self.timeout if deadline is None else deadline
        for _ in range(1 + int(self.timeout / SERIAL_POLL * 4) + 16 * MAX_LINE):
            line = self._lines.pop()
            if line is not None:
                return line
            if self._aborted:
                raise ConnectionLost(f"{self.name}: link aborted for an emergency stop")
            if time.monotonic() >= deadline:
                break
            try:
                chunk = self._port.read(max(1, self._port.in_waiting))
            except Exception as e:
                raise ConnectionLost(f"{self.name}: receive failed: {e}") from None
            self._lines.feed(chunk)
        raise ConnectionLost(f"{self.name}: no complete reply line within {self.timeout} s "
                             f"(lost connection, or another baud rate)")

    def unread(self) -> bytes:
        """Bytes received and not yet read as a line, with those waiting in the port."""
        try:
            waiting = self._port.in_waiting
            if waiting:
                self._lines.feed(self._port.read(waiting))
        except Exception:  # a closed port: the next read says so
            pass
        return self._lines.held()

    def abort(self) -> None:
        """A blocked read returns within `SERIAL_POLL` and raises."""
        self._aborted = True
        with contextlib.suppress(Exception):
            self._port.cancel_read()

    def reopen(self, timeout: float) -> SerialTransport:
        """The same port opened a second time. A serial line is one byte stream, so what
        the controller still sends (the stuck exchange's replies, those of the stop
        written on it) is read and dropped first, until the line is quiet for
        `SERIAL_QUIET` s (at most `timeout`): the stop's replies are then its own."""
        second = SerialTransport(self.device, baudrate=self.baudrate, timeout=timeout)
        second.drain(min(timeout, SERIAL_QUIET), timeout)
        return second

    def drain(self, quiet: float, limit: float) -> None:
        """Drop input until none came for `quiet` s, or for at most `limit` s."""
        end = time.monotonic() + limit
        calm = time.monotonic() + quiet
        for _ in range(1 + int(limit / SERIAL_POLL * 4)):
            now = time.monotonic()
            if now >= calm or now >= end:
                break
            try:
                chunk = self._port.read(max(1, self._port.in_waiting))
            except Exception as e:
                raise ConnectionLost(f"{self.name}: receive failed: {e}") from None
            if chunk:
                calm = time.monotonic() + quiet
        self._lines = LineBuffer(self.name)

    def close(self) -> None:
        """Close the port."""
        with contextlib.suppress(Exception):
            self._port.close()


class LineLink:
    """Pipelined request/reply over a transport: write many lines, read the replies."""

    def __init__(self, transport: Transport, *, eol: bytes = b"\n") -> None:
        self.transport = transport
        self.eol = eol
        self.lock = threading.RLock()
        self.broken: str | None = None
        self.owed = 0  # replies of an interrupted exchange still to be read
        self.writes = 0  # exchanges whose lines were written (`urgent` says which went out)
        self.stopped = False
        """set by `urgent` (under the lock): streamed setpoints are refused until a new
        explicit move, so none racing a stop goes out after it"""

    def exchange(self, lines: list[str], n_replies: int, *,
                 motion: Motion = None) -> list[str]:
        """Send `lines` in one write and read `n_replies` lines back, all within one
        `timeout` of the transport.

        `motion` says whether the lines start motion: "streamed" (a control loop's
        setpoint, refused with StationError after a stop) or "new" (an explicit move,
        which ends the stop). If an exchange is interrupted (Ctrl-C, another exception)
        after its write, the replies it still owes are read and dropped before the next
        one, so a stop sent right after an interruption is not confused by stale replies.
        """
        with self.lock:
            if self.broken:
                raise ConnectionLost(self.broken)
            if motion == "streamed" and self.stopped:
                raise StationError(f"{self.transport.name}: setpoint refused: the axes were "
                                   f"stopped")
            self.stopped = self.stopped and motion != "new"
            replies: list[str] = []
            expected = 0
            deadline = time.monotonic() + self.transport.timeout
            try:
                for _ in range(self.owed):
                    self.transport.readline(deadline)
                    self.owed -= 1
                self._check_in_step("before the exchange", lines)
                if lines:
                    self.transport.write(self._encode(lines))
                    self.writes += 1
                expected = n_replies
                for _ in range(n_replies):
                    replies.append(self.transport.readline(deadline).decode("ascii",
                                                                            "replace"))
                self._check_in_step(f"after its {n_replies} replies", lines)
                return replies
            except ConnectionLost as e:
                self.fail(str(e))
                raise ConnectionLost(self.broken or str(e)) from None
            except BaseException:
                self.owed += expected - len(replies)
                raise

    def _check_in_step(self, when: str, lines: list[str]) -> None:
        """ConnectionLost if a byte came that no command asked for (a line more than
        asked, or a stale one from an earlier command): every later reply would be read
        one line late. Blanks and CRs alone are no line (a peer ending its lines LF CR
        leaves a CR before the next reply, which strips it)."""
        extra = self.transport.unread()
        if extra.strip(b" \t\r"):
            line = extra.split(b"\n", 1)[0].rstrip(b"\r").decode("ascii", "replace")
            asked = "; ".join(lines)[:60] or "nothing"
            raise ConnectionLost(f"{self.transport.name}: a reply line more than asked "
                                 f"({line[:40]!r}, {when}, asked {asked}): the replies are "
                                 f"out of step")

    def _encode(self, lines: list[str]) -> bytes:
        return b"".join(s.encode("ascii") + self.eol for s in lines)

    def fail(self, reason: str) -> None:
        """Mark the link unusable (lost, or out of step with the controller's replies)."""
        self.broken = self.broken or reason

    def urgent(self, lines: list[str], n_replies: int, *, grace: float = STOP_GRACE,
               after: After | None = None) -> list[str]:
        """Send stop `lines` now and return their replies, whatever the link's state.

        On a healthy link this is an `exchange` (waiting at most `grace` s for one running
        in another thread). On a broken link, or one stuck in another thread, the lines
        are written anyway (after an end of line that terminates any partial command),
        the link is aborted so the stuck reader fails at once, and the lines are sent
        again on a second connection (line deadline `CONFIRM_TIMEOUT`), whose replies are
        returned. `after(link, replies)`, if given, runs on the link that returned them (the
        second connection is still open then: an MCS2 error count is read where it was
        counted) and its result is returned instead. When no connection confirms the stop,
        ConnectionLost says whether it was written on the failed link, whether a second
        connection opened, and whether the stop was written on it.
        """
        if self.lock.acquire(timeout=grace):
            try:
                self.stopped = True
                if not self.broken:
                    with contextlib.suppress(ConnectionLost):
                        replies = self.exchange(lines, n_replies)
                        return replies if after is None else after(self, replies)
            finally:
                self.lock.release()
        else:
            self.stopped = True  # the link is failed too: nothing more goes out on it
            self.fail(f"{self.transport.name}: link stuck, preempted by an emergency stop")
        first = "not written on the failed link"
        with contextlib.suppress(ConnectionLost):
            self.transport.write(self.eol + self._encode(lines))
            first = "written on the failed link"
        self.transport.abort()
        try:
            confirm = min(self.transport.timeout, CONFIRM_TIMEOUT)
            second = LineLink(self.transport.reopen(confirm), eol=self.eol)
        except ConnectionLost as e:
            raise ConnectionLost(f"stop {first}; no second connection: {e}") from None
        try:
            replies = second.exchange(lines, n_replies)
        except ConnectionLost as e:
            second.close()
            how = ("written on a second connection, not confirmed" if second.writes
                   else "not written on a second connection")
            raise ConnectionLost(f"stop {first}; {how}: {e}") from None
        try:
            return replies if after is None else after(second, replies)
        finally:
            second.close()

    def close(self) -> None:
        """Close the transport."""
        self.broken = self.broken or "link closed"
        self.transport.close()
