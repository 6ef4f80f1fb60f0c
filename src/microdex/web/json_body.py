"""JSON request bodies read as the CLI reads JSON files, before FastAPI reads them: UTF-8
text, nested within the `depth` budget, no integer beyond `MAX_DIGITS` digits, every
number finite; anything else an InputError naming the rule (Starlette answered "There was
an error parsing the body" to a binary, deep or huge-integer body)."""

from __future__ import annotations

import email.message
import json
import math
from collections.abc import Callable, Coroutine
from typing import Any, NoReturn

from fastapi import Request, Response, params
from fastapi.routing import APIRoute

from microdex.errors import InputError
from microdex.io.text_input import check_nesting, decode_text, integer_parser

WHERE = "body"


def _finite(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise InputError(WHERE, text, "is beyond a float's range (about 1.8e308)")
    return value


def _no_constant(name: str) -> NoReturn:
    raise InputError(WHERE, name, "is not a JSON number (JSON has no NaN or infinity)")


def parse_body(data: bytes) -> Any:
    """The JSON value of a request body, or an InputError naming what it breaks."""
    text = decode_text(data, WHERE)
    check_nesting(text, WHERE, "json")
    try:
        return json.loads(text, parse_int=integer_parser(WHERE), parse_float=_finite,
                          parse_constant=_no_constant)
    except json.JSONDecodeError as e:
        raise InputError(WHERE, None, f"is not valid JSON: {e.msg} (line {e.lineno} column "
                                      f"{e.colno})") from None


def check_content_type(value: str | None) -> None:
    """Refuse a body sent as another type than JSON (FastAPI handed its bytes to the
    model, which answered that the body must be a valid dictionary)."""
    if not value:
        raise InputError("content-type", None, "is missing: a JSON body is sent as "
                                               "application/json")
    message = email.message.Message()
    message["content-type"] = value
    subtype = message.get_content_subtype()
    if message.get_content_maintype() != "application" or not (
            subtype == "json" or subtype.endswith("+json")):
        raise InputError("content-type", value[:80], "must be application/json for a JSON "
                                                     "body")


class JsonBodyRoute(APIRoute):
    """A route whose JSON body, when it takes one, is checked by `parse_body` first (a
    route without a body, such as the emergency stop, takes any)."""

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        field = self.body_field
        if field is None or isinstance(field.field_info, params.Form):
            return handler

        async def checked(request: Request) -> Response:
            data = await request.body()
            if data:  # an empty body is the model's to refuse: "body is required"
                check_content_type(request.headers.get("content-type"))
                parse_body(data)
            return await handler(request)
        return checked
