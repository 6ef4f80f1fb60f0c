"""Security of the web app: token on every request, loopback Host, body size, serve()."""

from __future__ import annotations

import warnings
from typing import Any

import pytest

from microdex.web import command as web_command
from microdex.web import create_app
from microdex.web.security import is_loopback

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


def test_loopback_detection() -> None:
    assert is_loopback("127.0.0.1") and is_loopback("localhost") and is_loopback("::1")
    assert not is_loopback("0.0.0.0") and not is_loopback("192.168.0.2")


def test_serve_demands_a_token_off_loopback(monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    calls: list[dict[str, Any]] = []
    import uvicorn

    monkeypatch.setattr(uvicorn, "run", lambda app, **kw: calls.append({"app": app, **kw}))
    web_command.serve(host="0.0.0.0", port=8123, token="")
    out = capsys.readouterr().out
    token = calls[-1]["app"].state.token
    assert token and len(token) >= 24 and f"access token: {token}" in out
    assert f"http://0.0.0.0:8123/?token={token}" in out
    assert calls[-1]["host"] == "0.0.0.0" and calls[-1]["port"] == 8123

    web_command.serve()  # loopback: no token
    assert calls[-1]["app"].state.token is None and calls[-1]["host"] == "127.0.0.1"
    assert "token" not in capsys.readouterr().out

    web_command.serve(host="127.0.0.1", port=8000, token="given")
    assert calls[-1]["app"].state.token == "given"
    assert "access token" not in capsys.readouterr().out


def test_access_rules() -> None:
    assert web_command.access("127.0.0.1", "") is None
    assert web_command.access("::1", "") is None
    assert web_command.access("10.0.0.1", "abc") == "abc"
    a, b = web_command.access("0.0.0.0", ""), web_command.access("0.0.0.0", "")
    assert a and b and a != b
