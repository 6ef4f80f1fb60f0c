"""Hostile request bodies: every one is a 422 whose line names the field, the value and the
rule, as the CLI's errors do (binary, non-UTF-8, deep or huge-integer bodies got
Starlette's "There was an error parsing the body", malformed JSON "body.1: JSON decode
error", and wrong types pydantic's "Input should be a valid dictionary")."""

from __future__ import annotations

import warnings
from typing import Any

import pytest

with warnings.catch_warnings():  # starlette's TestClient prefers httpx2; httpx works
    warnings.filterwarnings("ignore", "Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from microdex.budgets import Budgets
from microdex.web import create_app

JSON = {"X-Microdex": "1", "Content-Type": "application/json"}
BODY_PATHS = ["/api/design", "/api/plan", "/api/scenes/validate", "/api/campaigns",
              "/api/station/connect", "/api/station/runs", "/api/simulate"]
DEPTH = Budgets().depth


@pytest.fixture(scope="module")
def client() -> TestClient:
    return TestClient(create_app(), base_url="http://127.0.0.1")


def one_line_422(r: Any) -> str:
    assert r.status_code == 422, (r.status_code, r.text)
    msg: str = r.json()["error"]
    assert msg and "\n" not in msg and len(msg) < 400, msg
    return msg


HOSTILE = [  # (body, the line's start, words it holds)
    (b"\x00\xff\xfe\x80\x01", "body is binary, not UTF-8 text", ()),
    ('{"scene": "\xe9"}'.encode("latin-1"), "body is not UTF-8 text (byte 0xe9 at offset 11)",
     ()),
    (b"{not json", "body is not valid JSON: Expecting property name", ("line 1 column 2",)),
    (b'{"scene": {}} xyz', "body is not valid JSON: Extra data", ("line 1 column 15",)),
    (b"[" * 5000 + b"]" * 5000, "budget depth exceeded: body", ("5000 deep",)),
    (b'{"a":' * (DEPTH + 1) + b"1" + b"}" * (DEPTH + 1), "budget depth exceeded: body",
     (f"{DEPTH + 1} deep",)),
    (b'{"scene": ' + b"9" * 5000 + b"}", "body holds an integer of 5000 digits", ()),
    (b'{"scene": 1e999}', "body: '1e999' is beyond a float", ()),
    (b'{"scene": -Infinity}', "body: '-Infinity' is not a JSON number", ()),
    (b'{"scene": NaN}', "body: 'NaN' is not a JSON number", ()),
]


@pytest.mark.parametrize("path", BODY_PATHS)
@pytest.mark.parametrize(("body", "start", "words"), HOSTILE)
def test_a_body_that_is_not_json_is_named(client: TestClient, path: str, body: bytes,
                                          start: str, words: tuple[str, ...]) -> None:
    msg = one_line_422(client.post(path, content=body, headers=JSON))
    assert msg.startswith(start) and all(w in msg for w in words), msg


@pytest.mark.parametrize(("body", "line"), [
    (b'{"scene": 5}', "body.scene: 5 must be a JSON object"),
    (b'{"scene": "abc"}', "body.scene: 'abc' must be a JSON object"),
    (b'{"scene": {"object": 3}}', "body.scene.object: 3 must be a JSON object"),
    (b"[1, 2, 3]", "body: [1, 2, 3] must be a JSON object"),
    (b'"hello"', "body: 'hello' must be a JSON object"),
    (b"null", "body is required"),
    (b"{}", "body.scene is required"),
    (b'{"scene": {}, "workers": "two"}', "body.workers: 'two' must be an integer"),
    (b'{"scene": {}, "workers": 1.5}', "body.workers: 1.5 must be an integer"),
    (b'{"scene": {}, "workers": 0}', "body.workers: 0 must be greater than or equal to 1"),
    (b'{"scene": {}, "plan_id": 7}', "body.plan_id: 7 must be a string"),
    # one of two types: named as the field, not as pydantic's "body.campaign.dict[str,any]"
    (b'{"scene": {}, "campaign": 5}',
     "body.campaign: 5 must be a [campaign] table (a JSON object) or its TOML text (a string)"),
    (b'{"scene": {}, "campaign": [1]}', "body.campaign: [1] must be a [campaign] table (a "
                                        "JSON object) or its TOML text (a string)"),
])
def test_a_value_of_the_wrong_type_is_named_with_its_rule(client: TestClient, body: bytes,
                                                          line: str) -> None:
    msg = one_line_422(client.post("/api/campaigns", content=body, headers=JSON))
    assert msg == line, msg


@pytest.mark.parametrize(("body", "line"), [
    (b'{"period_s": "fast", "plan_id": "x"}', "body.period_s: 'fast' must be a number"),
    (b'{"period_s": 1, "plan_id": "x"}',
     "body.period_s: 1 must be less than or equal to 0.1"),
    (b'{"plan_id": "x", "closed_loop": "yes"}',
     "body.closed_loop: 'yes' must be true or false"),
])
def test_a_run_request_of_the_wrong_type_is_named(client: TestClient, body: bytes,
                                                  line: str) -> None:
    assert client.post("/api/station/connect", json={"url": "sim"},
                       headers={"X-Microdex": "1"}).status_code == 200
    msg = one_line_422(client.post("/api/station/runs", content=body, headers=JSON))
    assert msg == line, msg


@pytest.mark.parametrize("kind", ["text/plain", "application/x-www-form-urlencoded", None])
def test_a_body_sent_as_another_type_than_json_says_so(client: TestClient,
                                                       kind: str | None) -> None:
    headers = {"X-Microdex": "1"} | ({} if kind is None else {"Content-Type": kind})
    msg = one_line_422(client.post("/api/design", content=b'{"scene": {}}', headers=headers))
    assert msg == ("content-type is missing: a JSON body is sent as application/json"
                   if kind is None else
                   f"content-type: {kind!r} must be application/json for a JSON body"), msg


def test_the_emergency_stop_takes_any_body(client: TestClient) -> None:
    """The stop reads no body: a hostile one must not keep it from stopping."""
    assert client.post("/api/station/connect", json={"url": "sim"},
                       headers={"X-Microdex": "1"}).status_code == 200
    r = client.post("/api/station/estop", content=b"\x00\xff" + b"[" * 5000, headers=JSON)
    assert r.status_code == 200, r.text


def test_a_validators_own_words_are_kept_as_the_rule() -> None:
    """A validator's ValueError ("Value error, is not ...") is its rule as it is: only
    pydantic's "Input should ..." becomes "must ..." (it read "must is not ...")."""
    from pydantic import BaseModel, ValidationError, field_validator

    from microdex.web.handlers import validation_message

    class Finger(BaseModel):
        finger: int

        @field_validator("finger")
        @classmethod
        def _known(cls, value: int) -> int:
            if value not in (1, 2, 3):
                raise ValueError("is not a finger of the hand (1, 2 or 3)")
            return value

    with pytest.raises(ValidationError) as got:
        Finger(finger=4)
    assert validation_message(got.value.errors()) == (
        "finger: 4 is not a finger of the hand (1, 2 or 3)")
