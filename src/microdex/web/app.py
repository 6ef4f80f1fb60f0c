"""`create_app`: the FastAPI app of `microdex serve` — JSON API, one page, its static files."""

from __future__ import annotations

import contextlib
import sys
import tempfile
import threading
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

from fastapi import FastAPI, HTTPException, Request
from fastapi.responses import FileResponse, HTMLResponse, Response

from microdex import __version__
from microdex.web import analysis, campaigns, scenes, station
from microdex.web.handlers import install
from microdex.web.models import ErrorOut, Health
from microdex.web.security import LOOPBACK_HOSTS, TOKEN_COOKIE, Guard, request_token
from microdex.web.state import Budgets, StateDep, WebState
from microdex.web.workers import WorkerPool

STATIC = Path(__file__).resolve().parent / "static"
MAX_BODY = 128 * 1024
SWITCH = 0.001
"""interpreter lock switch interval (s; Python's default 5 ms): a waking e-stop thread or
control loop waits at most this long for a thread that computes"""
STATIC_FILES = {"app.js": "text/javascript", "style.css": "text/css"}
FAVICON = ('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 16 16">'
           '<rect x="4" y="5" width="8" height="8" fill="#5b6270"/>'
           '<circle cx="3" cy="9" r="2" fill="#1f77b4"/><circle cx="13" cy="9" r="2" '
           'fill="#ff7f0e"/><rect y="13" width="16" height="3" fill="#c9ced6"/></svg>')
ERRORS: dict[int | str, dict[str, Any]] = {
    code: {"model": ErrorOut} for code in (400, 401, 403, 404, 409, 413, 422)}


def plotly_js() -> Path:
    """plotly.min.js from the installed plotly package (no CDN: stations are offline)."""
    import plotly

    return Path(plotly.__file__).resolve().parent / "package_data" / "plotly.min.js"


def create_app(token: str | None = None, *, examples_dir: Path | None = None,
               run_dir: Path | None = None,
               station_factory: Callable[[str], Any] | None = None,
               allowed_hosts: tuple[str, ...] = LOOPBACK_HOSTS,
               max_body: int = MAX_BODY, budgets: Budgets | None = None,
               workers: int | None = None) -> FastAPI:
    """The web app: JSON API, page and static files behind the guard (`security`).

    `token` None answers only connections to 127.0.0.1 / ::1 with a loopback Host header;
    otherwise the token is required on every request. State-changing requests need the
    header `X-Microdex` (the page sends it) or the token, and no foreign Origin. `run_dir`
    holds the station run logs (a temporary folder by default); `station_factory(url)`
    builds a station (default `station_from_url`); `budgets` bounds the heavy work, done in
    a pool of `workers` processes (default: the process's shared pool of two).
    """
    api = FastAPI(title="microdex", version=__version__, responses=ERRORS, lifespan=_lifespan,
                  docs_url=None, redoc_url=None,  # their pages load scripts from a CDN
                  description="Design, plan, simulate, run campaigns and drive the station.")
    api.state.web = WebState(
        examples_dir=examples_dir or scenes.default_examples_dir(),
        run_dir=run_dir or Path(tempfile.mkdtemp(prefix="microdex-web-")),
        station_factory=station_factory or station.default_factory,
        budgets=budgets or Budgets(),
        work=WorkerPool.shared() if workers is None else WorkerPool(workers))
    api.state.token = token
    install(api)
    for r in (scenes.router, analysis.router, campaigns.router, station.router):
        api.include_router(r)
    _pages(api)
    api.add_middleware(Guard, token=token, max_body=max_body, allowed_hosts=allowed_hosts)
    return api


@contextlib.asynccontextmanager
async def _lifespan(api: FastAPI) -> AsyncIterator[None]:
    """Start the workers (in the background); on shutdown, stop any run (every axis), close
    the station, end the workers. The interpreter lock changes hands every `SWITCH` s."""
    sys.setswitchinterval(SWITCH)
    threading.Thread(target=api.state.web.work.start, daemon=True,
                     name="microdex-web-workers").start()
    yield
    web: WebState = api.state.web
    if web.station is not None:
        web.station.close()
        web.station = None
    campaigns.stop_all(web)
    if web.work is not WorkerPool.shared():
        web.work.close()


def _pages(api: FastAPI) -> None:
    @api.get("/", response_class=HTMLResponse, include_in_schema=False)
    def index(request: Request) -> Response:
        html = (STATIC / "index.html").read_text(encoding="utf-8")
        resp = HTMLResponse(html, headers={"cache-control": "no-store"})
        token = request.app.state.token
        if token is not None and request_token(request.scope) == token:
            resp.set_cookie(TOKEN_COOKIE, token, httponly=True, samesite="strict")
        return resp

    @api.get("/favicon.svg", include_in_schema=False)
    def favicon() -> Response:
        return Response(FAVICON, media_type="image/svg+xml",
                        headers={"cache-control": "max-age=86400"})

    @api.get("/static/plotly.min.js", include_in_schema=False)
    def plotly() -> FileResponse:
        return FileResponse(plotly_js(), media_type="text/javascript",
                            headers={"cache-control": "max-age=86400"})

    @api.get("/static/{name}", include_in_schema=False)
    def static(name: str) -> FileResponse:
        if name not in STATIC_FILES:
            raise HTTPException(404, f"no static file {name[:64]!r}")
        return FileResponse(STATIC / name, media_type=STATIC_FILES[name],
                            headers={"cache-control": "no-cache"})

    @api.get("/api/health", response_model=Health, tags=["server"])
    def health(request: Request, state: StateDep) -> Health:
        """Version and what this server offers."""
        return Health(version=__version__, token_required=request.app.state.token is not None,
                      campaign_available=campaigns.available(),
                      station_available=True, jobs_running=state.work.running)
