"""An urgent stop that no connection confirms says what went out: whether the stop was
written on the failed link, whether a second connection opened, whether the stop was
written on it. Each claim is checked against the bytes the peer received (it used to say
"not confirmed on a second connection" with the stop written there, or "not sent" when
only the second connection had sent it)."""

from __future__ import annotations

import contextlib
import socket
import threading
import time

import pytest

from microdex.station import ConnectionLost
from microdex.station.transport import LineLink, TcpTransport


class RecordingPeer:
    """A TCP peer that records what each connection sent. The first connection is never
    answered; later ones are refused ("refused"), never answered ("silent"), or answered
    "ok" per line ("answers")."""

    def __init__(self, later: str) -> None:
        self.later = later
        self.received: list[bytearray] = []
        self._sock = socket.socket()
        self._sock.bind(("127.0.0.1", 0))
        self._sock.listen(4)
        self.port = self._sock.getsockname()[1]
        self._done = threading.Event()
        self._threads: list[threading.Thread] = []
        self._conns: list[socket.socket] = []
        self._accept = threading.Thread(target=self._serve, daemon=True)
        self._accept.start()

    def _serve(self) -> None:
        self._sock.settimeout(0.05)
        while not self._done.is_set():
            try:
                conn, _ = self._sock.accept()
            except OSError:
                continue
            got = bytearray()
            self.received.append(got)
            self._conns.append(conn)
            answer = len(self.received) > 1 and self.later == "answers"
            if len(self.received) == 1 and self.later == "refused":
                self._sock.close()  # a controller that takes one connection only
            th = threading.Thread(target=self._read, args=(conn, got, answer), daemon=True)
            th.start()
            self._threads.append(th)
            if self.later == "refused":
                return

    def _read(self, conn: socket.socket, got: bytearray, answer: bool) -> None:
        conn.settimeout(0.05)
        while not self._done.is_set():
            try:
                chunk = conn.recv(4096)
            except TimeoutError:
                continue
            except OSError:
                return
            if not chunk:
                return
            got += chunk
            if answer:
                with contextlib.suppress(OSError):
                    conn.sendall(b"ok\n" * chunk.count(b"\n"))

    def wait_for(self, n_connections: int) -> None:
        deadline = time.monotonic() + 5.0
        while len(self.received) < n_connections and time.monotonic() < deadline:
            time.sleep(0.01)

    def close(self) -> None:
        self._done.set()
        for th in [self._accept, *self._threads]:
            th.join(timeout=5)
        for conn in self._conns:
            conn.close()
        with contextlib.suppress(OSError):
            self._sock.close()


class UnwritableSecond(TcpTransport):
    """A TCP link whose second connection opens but cannot send (its write side shut)."""

    def reopen(self, timeout: float) -> TcpTransport:
        second = TcpTransport(self.host, self.port, timeout=timeout)
        second._sock.shutdown(socket.SHUT_WR)
        return second


CASES = [  # (the first link's write works, the later connections, the words expected)
    (True, "refused", "stop written on the failed link; no second connection: cannot connect"),
    (False, "refused",
     "stop not written on the failed link; no second connection: cannot connect"),
    (True, "unwritable",
     "stop written on the failed link; not written on a second connection: "),
    (False, "unwritable",
     "stop not written on the failed link; not written on a second connection: "),
    (True, "silent",
     "stop written on the failed link; written on a second connection, not confirmed: "),
    (False, "silent",
     "stop not written on the failed link; written on a second connection, not confirmed: "),
]


@pytest.mark.parametrize(("first_ok", "later", "words"), CASES)
def test_an_unconfirmed_stop_says_what_went_out(first_ok: bool, later: str,
                                                words: str) -> None:
    peer = RecordingPeer("silent" if later == "unwritable" else later)
    kind = UnwritableSecond if later == "unwritable" else TcpTransport
    link = LineLink(kind("127.0.0.1", peer.port, timeout=0.5))
    try:
        peer.wait_for(1)
        link.fail("test: the link stopped answering")
        if not first_ok:
            link.transport._sock.shutdown(socket.SHUT_WR)  # type: ignore[attr-defined]
        with pytest.raises(ConnectionLost) as info:
            link.urgent([":S0"], 1)
    finally:
        link.close()
        time.sleep(0.1)  # the peer's reader takes what was in flight
        peer.close()
    message = str(info.value)
    assert message.startswith(words) and "\n" not in message, message
    assert (b":S0" in peer.received[0]) == first_ok, peer.received
    second_sent = len(peer.received) > 1 and b":S0" in peer.received[1]
    assert second_sent == ("; written on a second connection" in message), peer.received


def test_a_stop_confirmed_on_the_second_connection_returns_its_replies() -> None:
    peer = RecordingPeer("answers")
    link = LineLink(TcpTransport("127.0.0.1", peer.port, timeout=0.5))
    try:
        peer.wait_for(1)
        link.fail("test: the link stopped answering")
        assert link.urgent([":S0", ":S1"], 2) == ["ok", "ok"]
    finally:
        link.close()
        peer.close()
    assert b":S0\n:S1\n" in peer.received[0] and peer.received[1] == b":S0\n:S1\n"
