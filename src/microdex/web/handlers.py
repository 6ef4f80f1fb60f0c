"""Exception handlers: every refusal is a 4xx whose body is `{"error": one line}`."""

from __future__ import annotations

from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

from microdex.errors import InputError, MicrodexError, PlanningError


def one_line(message: object) -> str:
    """Collapse a message onto one line."""
    return " ".join(str(message).split())


def status_of(error: MicrodexError) -> int:
    """422 for bad input and impossible tasks, 400 for other refusals (station, ...)."""
    return 422 if isinstance(error, InputError | PlanningError) else 400


def validation_message(errors: list[Any]) -> str:
    """The first pydantic error as `body.field: message` (+ how many more)."""
    if not errors:
        return "invalid request"
    e = errors[0]
    loc = ".".join(str(p) for p in e.get("loc", ()))
    msg = e.get("msg", "invalid")
    if e.get("type") == "extra_forbidden":
        msg = "is not a known field"
    elif e.get("type") == "lone_surrogate":
        loc += e["ctx"]["path"]
    elif e.get("type") == "string_pattern_mismatch":
        msg = f"{str(e.get('input'))[:80]!r} is not of the form {e['ctx']['pattern']}"
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return one_line(f"{loc}: {msg}{more}")


def install(app: FastAPI) -> None:
    """Register the handlers on `app`."""

    @app.exception_handler(MicrodexError)
    async def _microdex(_: Request, exc: MicrodexError) -> JSONResponse:
        return JSONResponse({"error": one_line(exc)}, status_code=status_of(exc))

    @app.exception_handler(RequestValidationError)
    async def _validation(_: Request, exc: RequestValidationError) -> JSONResponse:
        return JSONResponse({"error": validation_message(list(exc.errors()))},
                            status_code=422)

    @app.exception_handler(HTTPException)
    async def _http(_: Request, exc: HTTPException) -> JSONResponse:
        return JSONResponse({"error": one_line(exc.detail)}, status_code=exc.status_code,
                            headers=getattr(exc, "headers", None))
