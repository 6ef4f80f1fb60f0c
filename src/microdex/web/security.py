"""The request guard: token, connection address, Host, origin and body size (pure ASGI).

* With a token, every HTTP request must carry it: header `X-Microdex-Token`,
  `Authorization: Bearer ...`, query `?token=` or the `microdex_token` cookie that the
  page sets when it is opened with `?token=`.
* Without a token, a request is answered only when its connection arrived on 127.0.0.1 or
  ::1 (the socket's own address, never the Host header), and its Host header must name the
  loopback interface, which defeats DNS rebinding from a web page the operator visits.
* A state-changing request (any method but GET, HEAD, OPTIONS) must come from this
  server's own page or a program: an `Origin` other than the server's own is refused, and it
  must carry the header `X-Microdex` (which no cross-site page can send without a CORS
  preflight, never granted here) or the token in a header or the query — a cookie alone,
  which a browser adds by itself, is not enough.
* Bodies larger than `max_body` bytes are refused with 413 before any route runs.
"""

from __future__ import annotations

import json
import secrets
from collections.abc import Awaitable, Callable, MutableMapping
from http.cookies import SimpleCookie
from typing import Any
from urllib.parse import parse_qs

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

TOKEN_HEADER = "x-microdex-token"
TOKEN_COOKIE = "microdex_token"
PAGE_HEADER = "x-microdex"
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "::1")
LOOPBACK_ADDRESSES = ("127.0.0.1", "::1")
SAFE_METHODS = ("GET", "HEAD", "OPTIONS")


def is_loopback(host: str) -> bool:
    """True for the addresses served without a token: 127.0.0.1, ::1 and localhost.

    Other 127.x addresses are loopback too, but a token protects them like any other."""
    return host in LOOPBACK_HOSTS


def new_token() -> str:
    """A fresh random access token."""
    return secrets.token_urlsafe(24)


def _host_name(host_header: str) -> str:
    h = host_header.strip().lower()
    if h.startswith("["):
        return h[1:h.find("]")] if "]" in h else h
    return h.rsplit(":", 1)[0] if h.count(":") == 1 else h


def _headers(scope: Scope) -> dict[str, str]:
    return {k.decode("latin-1").lower(): v.decode("latin-1")
            for k, v in scope.get("headers", [])}


def request_token(scope: Scope, cookie: bool = True) -> str | None:
    """The token a request carries, from header, bearer, query or (when `cookie`) the
    cookie; None if none."""
    headers = _headers(scope)
    if TOKEN_HEADER in headers:
        return headers[TOKEN_HEADER]
    auth = headers.get("authorization", "")
    if auth.lower().startswith("bearer "):
        return auth[7:].strip()
    query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
    if "token" in query:
        return query["token"][-1]
    if cookie and "cookie" in headers:
        jar: SimpleCookie = SimpleCookie()
        try:
            jar.load(headers["cookie"])
        except Exception:  # a malformed cookie header carries no token
            return None
        if TOKEN_COOKIE in jar:
            return jar[TOKEN_COOKIE].value
    return None


async def _refuse(send: Send, status: int, message: str) -> None:
    body = json.dumps({"error": message}).encode()
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode())]})
    await send({"type": "http.response.body", "body": body})


def own_origin(scope: Scope, host_header: str) -> str:
    """The origin of this server as the page sees it: scheme and Host header."""
    return f"{scope.get('scheme', 'http')}://{host_header.strip().lower()}"


class Guard:
    """Check address, token, Host, origin and body size before the app sees a request."""

    def __init__(self, app: ASGIApp, *, token: str | None, max_body: int,
                 allowed_hosts: tuple[str, ...] = LOOPBACK_HOSTS) -> None:
        self.app = app
        self.token = token
        self.max_body = max_body
        self.allowed_hosts = allowed_hosts

    def _access(self, scope: Scope, headers: dict[str, str]) -> tuple[int, str] | None:
        """The token, or (without one) the loopback connection and Host."""
        if self.token is None:
            server = scope.get("server")
            address = str(server[0]) if server else "?"
            if address not in LOOPBACK_ADDRESSES:
                return 403, (f"address {address!r} is not served without a token: start the "
                             "server with a token to serve anything but 127.0.0.1 / ::1")
            host = _host_name(headers.get("host", ""))
            if host not in self.allowed_hosts:
                return 403, (f"host {host!r} is not allowed: without a token the server "
                             "answers only on the loopback interface")
            return None
        got = request_token(scope)
        if got is None:
            return 401, "a token is required (header X-Microdex-Token or ?token=)"
        if not self._is_token(got):
            return 401, "wrong token"
        return None

    def _is_token(self, got: str) -> bool:
        assert self.token is not None
        return secrets.compare_digest(got.encode("utf-8", "replace"), self.token.encode())

    def _same_origin(self, scope: Scope, headers: dict[str, str]) -> tuple[int, str] | None:
        """A state-changing request: not from another origin, and sent by our page or a
        program (header X-Microdex, or the token anywhere but in the cookie)."""
        if scope.get("method", "GET") in SAFE_METHODS:
            return None
        origin = headers.get("origin")
        if origin is not None and origin.strip().lower() != own_origin(
                scope, headers.get("host", "")):
            return 403, (f"cross-site request refused: origin {origin[:80]!r} is not this "
                         "server's")
        if PAGE_HEADER in headers:
            return None
        got = request_token(scope, cookie=False)
        if self.token is not None and got is not None and self._is_token(got):
            return None
        return 403, ("state-changing request refused: send the header X-Microdex: 1 (the "
                     "page does) or the token in X-Microdex-Token")

    def _deny(self, scope: Scope) -> tuple[int, str] | None:
        headers = _headers(scope)
        denied = self._access(scope, headers) or self._same_origin(scope, headers)
        if denied is not None:
            return denied
        length = headers.get("content-length")
        if length is not None:
            if not (length.isascii() and length.isdigit()):  # '²'.isdigit() is True
                return 400, f"content-length {length[:40]!r} is not a number"
            if len(length) > 18 or int(length) > self.max_body:  # no 5,000-digit int()
                return 413, (f"request body of {length[:40]} bytes exceeds {self.max_body} "
                             f"bytes")
        return None

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        denied = self._deny(scope)
        if denied is not None:
            await _refuse(send, *denied)
            return
        body, more = b"", True
        first: Message | None = None
        while more:
            msg = await receive()
            if msg["type"] != "http.request":
                first = msg
                break
            body += msg.get("body", b"")
            more = msg.get("more_body", False)
            if len(body) > self.max_body:
                await _refuse(send, 413, f"request body exceeds {self.max_body} bytes")
                return
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                if first is not None:
                    return first
                return {"type": "http.request", "body": body, "more_body": False}
            return await receive()

        await self.app(scope, replay, send)
