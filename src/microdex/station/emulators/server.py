"""A loopback line-protocol TCP server in threads, the base of the controller emulators."""

from __future__ import annotations

import contextlib
import socket
import threading
from collections.abc import Callable

from microdex.station.controller_physics import SimController

Handler = Callable[[str], list[str]]


class LineServer:
    """Serve one line protocol on 127.0.0.1 (port 0: an ephemeral port) in threads.

    Each received line goes to `handle`, whose reply lines are sent back with `eol`.
    An injected disconnect (see `SimController.inject`) closes the client sockets at
    the first command due after it, as a pulled cable would look from the host.
    With `per_segment`, each reply is sent on its own with Nagle's algorithm on, as many
    embedded TCP stacks do (by default all replies to one read go out in one write).
    """

    def __init__(self, controller: SimController, *, port: int = 0, eol: bytes = b"\n",
                 per_segment: bool = False) -> None:
        self.controller = controller
        self.eol = eol
        self.per_segment = per_segment
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind(("127.0.0.1", port))
        self._sock.listen(4)
        self._sock.settimeout(0.02)
        self.host, self.port = self._sock.getsockname()[:2]
        self._stop = threading.Event()
        self._clients: list[socket.socket] = []
        self._threads: list[threading.Thread] = []
        self._lock = threading.Lock()
        self.commands_served = 0

    # -- lifecycle -------------------------------------------------------------------
    def start(self) -> LineServer:
        """Start accepting connections; returns self."""
        t = threading.Thread(target=self._accept_loop, name=f"emulator:{self.port}", daemon=True)
        t.start()
        self._threads.append(t)
        return self

    def stop(self) -> None:
        """Close every socket and join the threads."""
        self._stop.set()
        self.drop_clients()
        with contextlib.suppress(OSError):
            self._sock.close()
        for t in self._threads:
            t.join(timeout=2.0)

    def __enter__(self) -> LineServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def drop_clients(self) -> None:
        """Close every client connection now (the controller reacts first)."""
        self.on_disconnect()
        with self._lock:
            clients, self._clients = self._clients, []
        for c in clients:
            with contextlib.suppress(OSError):
                c.shutdown(socket.SHUT_RDWR)
            c.close()

    def on_disconnect(self) -> None:
        """What the controller does when its host link drops (nothing by default)."""

    # -- protocol -------------------------------------------------------------------
    def handle(self, line: str) -> list[str]:
        """Replies to one command line (override)."""
        raise NotImplementedError

    def answer(self, buf: bytes) -> tuple[bytes, bytes] | None:
        """The replies to the complete lines of `buf`, and the incomplete rest; None once
        an injected disconnect has cut the link."""
        answered = self.answer_lines(buf)
        return None if answered is None else (b"".join(answered[0]), answered[1])

    def answer_lines(self, buf: bytes) -> tuple[list[bytes], bytes] | None:
        """`answer`, one reply (with its end of line) per item."""
        out: list[bytes] = []
        while b"\n" in buf:
            raw, buf = buf.split(b"\n", 1)
            if not self.controller.link_ok():
                return None
            line = raw.decode("ascii", "replace").strip()
            if not line:
                continue
            self.commands_served += 1
            out.extend(r.encode("ascii") + self.eol for r in self.handle(line))
        return out, buf

    # -- threads --------------------------------------------------------------------
    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            if not self.controller.link_ok():
                conn.close()
                continue
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 0 if self.per_segment else 1)
            conn.settimeout(0.05)
            with self._lock:
                self._clients.append(conn)
            t = threading.Thread(target=self._serve, args=(conn,), daemon=True,
                                 name=f"emulator-client:{self.port}")
            t.start()
            self._threads.append(t)

    def _serve(self, conn: socket.socket) -> None:
        buf = b""
        while not self._stop.is_set():
            try:
                chunk = conn.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                break
            if not chunk:
                break
            answered = self.answer_lines(buf + chunk)
            if answered is None:
                self.drop_clients()
                return
            out, buf = answered
            try:
                for segment in out if self.per_segment else [b"".join(out)] if out else []:
                    conn.sendall(segment)
            except OSError:
                break
        with self._lock:
            if conn in self._clients:
                self._clients.remove(conn)
        with contextlib.suppress(OSError):
            conn.close()
