"""Security of the web app: token on every request, the connection's address, loopback Host,
cross-site requests, body size, serve()."""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import time
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

import microdex.cli.serve as web_command
from microdex.web import create_app
from microdex.web.security import is_loopback
from microdex.web.server import background, free_port

with warnings.catch_warnings():  # starlette's TestClient prefers httpx2; httpx works
    warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

TOKEN = "s3cret-token"
PAGE = {"X-Microdex": "1"}  # what the page sends with every request


@pytest.fixture(scope="module")
def token_app() -> Any:
    return create_app(token=TOKEN)


@pytest.fixture
def guarded(token_app: Any) -> TestClient:
    """A fresh client (no cookie yet) on a token-protected app, reached off loopback."""
    return TestClient(token_app, base_url="http://192.0.2.10:8000")


@pytest.mark.parametrize("path", ["/", "/api/health", "/static/app.js", "/openapi.json",
                                  "/api/examples", "/static/plotly.min.js"])
def test_every_request_needs_the_token(guarded: TestClient, path: str) -> None:
    r = guarded.get(path)
    assert r.status_code == 401 and "token" in r.json()["error"]
    assert guarded.get(path, headers={"X-Microdex-Token": "wrong"}).status_code == 401
    assert guarded.get(path, headers={"X-Microdex-Token": TOKEN}).status_code == 200


def test_token_ways(guarded: TestClient) -> None:
    assert guarded.get("/api/health", headers={"Authorization": f"Bearer {TOKEN}"}
                       ).status_code == 200
    assert guarded.get("/api/health", params={"token": TOKEN}).status_code == 200
    assert guarded.get("/api/health", params={"token": "nope"}).status_code == 401
    assert guarded.post("/api/design", json={}).status_code == 401  # before any parsing
    h = guarded.get("/api/health", params={"token": TOKEN}).json()
    assert h["token_required"] is True


def test_page_sets_a_strict_cookie_that_carries_the_token() -> None:
    c = TestClient(create_app(token=TOKEN), base_url="http://192.0.2.10:8000")
    page = c.get("/", params={"token": TOKEN})
    cookie = page.headers["set-cookie"].lower()
    assert "microdex_token=" in cookie and "httponly" in cookie and "samesite=strict" in cookie
    assert c.get("/api/health").status_code == 200  # the client now sends the cookie
    c.cookies.clear()
    c.cookies.set("microdex_token", "forged")
    assert c.get("/api/health").status_code == 401


@pytest.mark.parametrize(("host", "ok"), [
    ("127.0.0.1:8000", True), ("localhost:8000", True), ("[::1]:8000", True),
    ("127.0.0.1", True), ("evil.example:8000", False), ("192.168.1.5:8000", False),
    ("127.0.0.1.evil.example", False), ("", False),
])
def test_without_token_only_loopback_hosts_are_answered(host: str, ok: bool) -> None:
    c = TestClient(create_app(), base_url="http://127.0.0.1")
    r = c.get("/api/health", headers={"host": host})
    assert (r.status_code == 200) is ok, (host, r.status_code)
    if not ok:
        assert r.status_code == 403 and "loopback" in r.json()["error"]


def test_bodies_are_size_limited() -> None:
    c = TestClient(create_app(max_body=1000), base_url="http://127.0.0.1", headers=PAGE)
    r = c.post("/api/design", content=b"{" + b" " * 2000 + b"}",
               headers={"content-type": "application/json"})
    assert r.status_code == 413 and "exceeds 1000 bytes" in r.json()["error"]

    def chunks() -> Any:  # no Content-Length: counted as it arrives
        for _ in range(5):
            yield b" " * 400

    r = c.post("/api/design", content=chunks(), headers={"content-type": "application/json"})
    assert r.status_code == 413
    r = c.post("/api/design", content=b"x", headers={"content-length": "abc"})
    assert 400 <= r.status_code < 500
    for digits in (b"\xb2", "\u0661".encode()):  # '²', Arabic-Indic one: isdigit(), not ASCII
        r = c.post("/api/design", content=b"x", headers={"content-length": digits})
        assert r.status_code == 400 and "is not a number" in r.json()["error"], r.text
    r = c.post("/api/design", content=b"x", headers={"content-length": "9" * 5000})
    assert r.status_code == 413 and "exceeds 1000 bytes" in r.json()["error"]


def test_loopback_detection() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.0.2")
    assert not is_loopback("127.0.0.2")  # loopback, but served with a token like any other


# ---------------------------------------------------------------- real servers, real sockets

@contextlib.contextmanager
def serving(*args: str) -> Iterator[list[str]]:
    """`microdex serve ARGS` in its own process; yields the lines it printed first."""
    proc = subprocess.Popen([sys.executable, "-c", "from microdex.cli import app; app()",
                             "serve", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    try:
        assert proc.stdout is not None
        lines = [proc.stdout.readline()]
        if lines[0].startswith("access token"):
            lines.append(proc.stdout.readline())
        yield lines
    finally:
        proc.terminate()
        try:
            proc.communicate(timeout=30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()


def wait_up(url: str, **kw: Any) -> httpx.Response:
    """The first answer of a server that is still starting (event: it accepts)."""
    deadline = time.monotonic() + 60
    while True:
        try:
            return httpx.get(url, timeout=10, **kw)
        except httpx.TransportError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.1)


def test_serve_on_127_0_0_2_prints_and_demands_a_token_whatever_the_host_header() -> None:
    port = free_port("127.0.0.2")
    with serving("--host", "127.0.0.2", "--port", str(port)) as lines:
        token = lines[0].removeprefix("access token:").strip()
        assert len(token) >= 24, lines
        base = f"http://127.0.0.2:{port}"
        assert lines[1].strip() == f"microdex serving on {base}/?token={token}"
        r = wait_up(f"{base}/api/health")
        assert r.status_code == 401 and "token" in r.json()["error"]
        forged = httpx.get(f"{base}/api/health", headers={"host": "127.0.0.1"})
        assert forged.status_code == 401  # the Host header decides nothing
        ok = httpx.get(f"{base}/api/health", headers={"X-Microdex-Token": token})
        assert ok.status_code == 200 and ok.json()["token_required"] is True
        page = httpx.get(f"{base}/", params={"token": token})
        assert page.status_code == 200 and "microdex_token=" in page.headers["set-cookie"]


def test_an_app_without_token_refuses_connections_to_any_other_address() -> None:
    with background(create_app(), host="127.0.0.2") as url:
        for host in ("127.0.0.1", "localhost", url.removeprefix("http://")):
            r = httpx.get(f"{url}/api/health", headers={"host": host})
            assert r.status_code == 403 and "127.0.0.2" in r.json()["error"], host
    with background(create_app()) as url:  # 127.0.0.1: served
        assert httpx.get(f"{url}/api/health").status_code == 200
        r = httpx.get(f"{url}/api/health", headers={"host": "evil.example"})
        assert r.status_code == 403  # DNS rebinding: a foreign name on our socket


# ---------------------------------------------------------------- cross-site requests

TOML = (Path(__file__).resolve().parent.parent / "examples" / "paper_220um.toml").read_bytes()


@pytest.fixture(scope="module")
def site() -> Iterator[str]:
    """A real loopback server connected to the simulated station."""
    with background(create_app()) as url:
        r = httpx.post(f"{url}/api/station/connect", json={"url": "sim"}, headers=PAGE)
        assert r.status_code == 200, r.text
        yield url


@pytest.mark.parametrize("headers", [
    {"origin": "http://evil.example"},  # what a cross-site fetch or form sends
    {"origin": "http://evil.example", "x-microdex": "1"},  # (a preflight would stop it)
    {"origin": "null"},  # sandboxed frames, file:// pages
    {},  # no Origin at all (old browsers, plain HTML forms): no page header either
    {"cookie": "microdex_token=anything"},
])
def test_cross_site_estop_and_upload_are_refused(site: str, headers: dict[str, str]) -> None:
    r = httpx.post(f"{site}/api/station/estop", headers=headers)
    assert r.status_code == 403 and "refused" in r.json()["error"]
    r = httpx.post(f"{site}/api/scenes/upload", headers=headers,
                   files={"file": ("s.toml", TOML, "text/plain")})
    assert r.status_code == 403
    r = httpx.post(f"{site}/api/station/connect", content=b'{"url": "sim"}',
                   headers={**headers, "content-type": "text/plain"})
    assert r.status_code == 403


def test_no_cors_preflight_is_granted(site: str) -> None:
    r = httpx.options(f"{site}/api/station/estop", headers={
        "origin": "http://evil.example", "access-control-request-method": "POST",
        "access-control-request-headers": "x-microdex"})
    assert "access-control-allow-origin" not in r.headers
    assert "access-control-allow-headers" not in r.headers


def test_same_origin_page_requests_still_work(site: str) -> None:
    own = {"origin": site, **PAGE}
    r = httpx.post(f"{site}/api/scenes/upload", headers=own,
                   files={"file": ("s.toml", TOML, "text/plain")})
    assert r.status_code == 200 and r.json()["name"] == "s.toml"
    r = httpx.post(f"{site}/api/station/estop", headers=own)
    assert r.status_code == 200 and r.json()["stopped"] is True
    assert httpx.post(f"{site}/api/station/estop", headers=PAGE).status_code == 200
    assert httpx.get(f"{site}/api/station", headers={"origin": "http://evil.example"}
                     ).status_code == 200  # reading is not changing (and CORS hides it)


def test_with_a_token_state_changes_need_it_in_a_header_or_the_query() -> None:
    c = TestClient(create_app(token=TOKEN), base_url="http://192.0.2.10:8000")
    c.get("/", params={"token": TOKEN})  # the cookie alone, as a browser would add it
    assert c.get("/api/health").status_code == 200
    r = c.post("/api/station/estop")
    assert r.status_code == 403 and "X-Microdex" in r.json()["error"]
    assert c.post("/api/station/estop", headers={"X-Microdex-Token": TOKEN}).status_code == 409
    assert c.post("/api/station/estop", params={"token": TOKEN}).status_code == 409
    assert c.post("/api/station/estop", headers=PAGE).status_code == 409  # no station yet


def test_serve_demands_a_token_off_loopback(monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    calls: list[dict[str, Any]] = []
    import uvicorn

    class Served:  # the server's start: the app and the socket it would serve on
        def __init__(self, config: uvicorn.Config) -> None:
            self.app = config.app

        def run(self, sockets: list[Any]) -> None:
            calls.append({"app": self.app, "address": sockets[0].getsockname()})
            sockets[0].close()

    monkeypatch.setattr(uvicorn, "Server", Served)
    web_command.serve(host="0.0.0.0", port=0, token="")
    out = capsys.readouterr().out
    token = calls[-1]["app"].state.token
    host, port = calls[-1]["address"]
    assert token and len(token) >= 24 and f"access token: {token}" in out
    assert host == "0.0.0.0" and f"http://0.0.0.0:{port}/?token={token}" in out and port > 0

    web_command.serve(port=0)  # loopback: no token
    assert calls[-1]["app"].state.token is None and calls[-1]["address"][0] == "127.0.0.1"
    assert "token" not in capsys.readouterr().out

    web_command.serve(host="127.0.0.1", port=0, token="given-token-16ch")
    assert calls[-1]["app"].state.token == "given-token-16ch"
    assert "access token" not in capsys.readouterr().out


def test_a_client_connecting_as_the_url_is_printed_is_not_refused(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A script reading the URL connects at once: the port is listening by then, so the
    connection waits in the backlog until the server runs (it was bound only, and the
    connection refused while the app was still being made)."""
    import socket

    import uvicorn

    answers: list[str] = []

    def connect_at_the_url(message: str) -> None:
        if "serving on" in message:
            port = int(message.rsplit(":", 1)[1].strip("/"))
            with socket.socket() as client:
                try:
                    client.connect(("127.0.0.1", port))
                    answers.append("connected")
                except ConnectionRefusedError:
                    answers.append("refused")

    class Served:
        def __init__(self, config: uvicorn.Config) -> None:
            pass

        def run(self, sockets: list[Any]) -> None:
            sockets[0].close()

    monkeypatch.setattr(web_command.typer, "echo", connect_at_the_url)
    monkeypatch.setattr(uvicorn, "Server", Served)
    web_command.serve(port=0)
    assert answers == ["connected"]


def test_serve_on_a_port_in_use_says_so_in_one_line_before_any_url() -> None:
    """It printed its URL, then uvicorn's `ERROR: [Errno 98] ...` and exit 3."""
    import socket

    from typer.testing import CliRunner

    from microdex.cli import app

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        res = CliRunner().invoke(app, ["serve", "--port", str(port)])
    assert res.exit_code == 2 and res.stdout == "", res.stdout
    assert res.stderr == (f"error: --port: {port} cannot be bound on 127.0.0.1 "
                          "(Address already in use)\n")


@pytest.mark.parametrize(("args", "words"), [
    (["--port", "99999"], "--port: 99999 must be within 0..65535"),
    (["--port", "-1"], "--port: -1 must be within 0..65535"),
    (["--host", "999.1.1.1"], "--host: '999.1.1.1' cannot be resolved"),
    (["--host", "\u2603"], "--host: '\u2603' cannot be resolved")])
def test_serve_refuses_a_bad_address_in_one_line(args: list[str], words: str) -> None:
    """A port out of range was a traceback from the socket's bind (OverflowError); a host
    that does not resolve, uvicorn's own log line and exit 3."""
    from typer.testing import CliRunner

    from microdex.cli import app

    res = CliRunner().invoke(app, ["serve", *args])
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert res.exit_code == 2 and res.stderr.count("\n") == 1, res.stderr
    assert res.stderr.startswith(f"error: {words}"), res.stderr


def test_access_rules() -> None:
    assert web_command.access("127.0.0.1", "") is None
    assert web_command.access("::1", "") is None
    assert web_command.access("10.0.0.1", "abc") == "abc"
    a, b = web_command.access("0.0.0.0", ""), web_command.access("0.0.0.0", "")
    assert a and b and a != b


@pytest.mark.parametrize("token", ["a&b", "a#b", "50%off", "two words", "line\nbreak",
                                   "p\u00e4sswort", "tab\there", "semi;colon"])
def test_serve_refuses_a_token_that_cannot_travel_in_its_url(
        monkeypatch: pytest.MonkeyPatch, token: str) -> None:
    """`--token 'a&b'` printed http://...:8000/?token=a&b, a URL whose token reads 'a':
    every request from it was refused (401); a newline broke the printed line in two."""
    import uvicorn
    from typer.testing import CliRunner

    from microdex.cli import app

    class Refused:
        def __init__(self, config: object) -> None:
            raise AssertionError("the server started")

    monkeypatch.setattr(uvicorn, "Server", Refused)
    res = CliRunner().invoke(app, ["serve", "--port", "0", "--token", token])
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert res.exit_code == 2 and res.stdout == "", res.stdout
    assert res.stderr.count("\n") == 1 and res.stderr.startswith("error: --token: "), \
        res.stderr
    assert "letters, digits" in res.stderr


def test_serve_takes_a_token_of_url_safe_characters(monkeypatch: pytest.MonkeyPatch) -> None:
    import uvicorn

    served: list[str] = []

    class Recorded:
        def __init__(self, config: object) -> None:
            pass

        def run(self, sockets: list[object]) -> None:
            served.append("run")
            for s in sockets:
                s.close()  # type: ignore[attr-defined]

    monkeypatch.setattr(uvicorn, "Server", Recorded)
    lines: list[str] = []
    monkeypatch.setattr(web_command.typer, "echo", lines.append)
    web_command.serve(port=0, token="Ab-9._~z" * 2)
    assert served == ["run"] and lines[-1].endswith("/?token=Ab-9._~zAb-9._~z")


@pytest.mark.parametrize("token", ["x", "abc", "Ab-9._~z", "a" * 15])
def test_serve_refuses_a_token_too_short_to_be_a_secret(
        monkeypatch: pytest.MonkeyPatch, token: str) -> None:
    """`--token x` served the dashboard to anyone who tried one character."""
    import uvicorn
    from typer.testing import CliRunner

    from microdex.cli import app

    class Refused:
        def __init__(self, config: object) -> None:
            raise AssertionError("the server started")

    monkeypatch.setattr(uvicorn, "Server", Refused)
    res = CliRunner().invoke(app, ["serve", "--port", "0", "--token", token])
    assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
    assert res.exit_code == 2 and res.stdout == "", res.stdout
    assert res.stderr == (f"error: --token: {token!r} must be at least 16 characters: a "
                          "shorter one can be guessed (leave --token out for a random one "
                          "of 32)\n"), res.stderr


def test_serve_refuses_a_token_too_long_for_a_request_header(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """`--token` of 100,000 letters served, printing a 100 KB URL that no request could
    carry: the server's header limit (h11: 16 KiB) refused them all."""
    import uvicorn
    from typer.testing import CliRunner

    from microdex.cli import app

    class Refused:
        def __init__(self, config: object) -> None:
            raise AssertionError("the server started")

    monkeypatch.setattr(uvicorn, "Server", Refused)
    res = CliRunner().invoke(app, ["serve", "--port", "0", "--token", "a" * 100_000])
    assert res.exit_code == 2 and res.stdout == "", res.stdout
    assert res.stderr.count("\n") == 1 and "must be at most 256 characters" in res.stderr
    web_command.check_token("a" * 256)


def test_the_generated_token_meets_the_minimum() -> None:
    from microdex.web.security import new_token

    for _ in range(20):
        token = new_token()
        web_command.check_token(token)
        assert len(token) == 32
