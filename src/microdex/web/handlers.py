"""Exception handlers: every refusal is a 4xx whose body is `{"error": one line}`."""

from __future__ import annotations

import re
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException

from microdex.errors import InputError, MicrodexError, PlanningError, shown


def one_line(message: object) -> str:
    """Collapse a message onto one line."""
    return " ".join(str(message).split())


def status_of(error: MicrodexError) -> int:
    """422 for bad input and impossible tasks, 400 for other refusals (station, ...)."""
    return 422 if isinstance(error, InputError | PlanningError) else 400


RULES = {
    "model_type": "must be a JSON object", "model_attributes_type": "must be a JSON object",
    "dict_type": "must be a JSON object", "list_type": "must be a JSON array",
    "tuple_type": "must be a JSON array", "string_type": "must be a string",
    "int_type": "must be an integer", "int_parsing": "must be an integer",
    "int_from_float": "must be an integer", "float_type": "must be a number",
    "float_parsing": "must be a number", "bool_type": "must be true or false",
    "bool_parsing": "must be true or false",
}
"""pydantic's error types in the project's words (its own: "Input should be a valid
dictionary or object to extract fields from")."""


def validation_message(errors: list[Any]) -> str:
    """The first pydantic error as `body.field: value rule` (+ how many more), the value
    abbreviated as every InputError's is."""
    if not errors:
        return "invalid request"
    e = errors[0]
    loc = ".".join(str(p) for p in e.get("loc", ()))
    kind = e.get("type")
    msg = re.sub(r"^\w+ should ", "must ", e.get("msg", "invalid").removeprefix("Value error, "))
    if kind == "extra_forbidden":
        line = f"{loc}: is not a known field"
    elif kind == "lone_surrogate":
        line = f"{loc}{e['ctx']['path']}: {msg}"
    elif kind == "string_pattern_mismatch":
        line = f"{loc}: {shown(e.get('input'))} is not of the form {e['ctx']['pattern']}"
    elif kind == "missing" or (loc == "body" and e.get("input") is None):
        line = f"{loc} is required"
    else:
        rule = RULES.get(kind or "", msg)
        line = f"{loc}: {shown(e.get('input'))} {rule}"
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return one_line(f"{line}{more}")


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
