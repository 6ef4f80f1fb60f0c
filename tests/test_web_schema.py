"""schemathesis over the whole OpenAPI schema of the app (a bounded, seeded run): never a 5xx,
and no request that the schema allows is refused by the request schema itself.

A scene travels as a scene-file mapping (or a TOML file), whose physics no JSON schema can
state: a schema-valid request whose scene is not a valid scene is refused with a 422 that
names the scene's field (`object.side: ...`), never with a request-validation message
(`body.x: ...`), which would mean that the schema and the handler disagree.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.specs.openapi.checks import positive_data_acceptance

from microdex.errors import InputError
from microdex.station import station_from_url
from microdex.web import create_app

PAGE = {"X-Microdex": "1"}  # what the page sends with every request
REQUEST_SCHEMA = ("body.", "query.", "path.", "header.", "cookie.")
SEMANTIC = {"/api/scenes/validate", "/api/scenes/upload", "/api/design", "/api/plan",
            "/api/campaigns", "/api/station/connect"}
"""operations whose body carries a scene, a campaign table or a station to reach"""


def sim_only(url: str, clock: Any = None) -> Any:
    """The fuzzed server never dials out: only the simulated station."""
    if url != "sim":
        raise InputError("station url", url, "must be sim in this test")
    return station_from_url("sim", clock=clock)


app = create_app(run_dir=Path(tempfile.mkdtemp(prefix="microdex-schema-")),
                 station_factory=sim_only)
schema = schemathesis.openapi.from_dict(app.openapi())
schema.app = app


@schema.parametrize()
@settings(max_examples=25, deadline=None, derandomize=True, database=None,
          suppress_health_check=list(HealthCheck))
def test_the_whole_schema(case: Any) -> None:
    semantic = case.operation.path in SEMANTIC
    response = case.call_and_validate(
        base_url="http://127.0.0.1", headers=PAGE,
        excluded_checks=[positive_data_acceptance] if semantic else [])
    assert response.status_code < 500, (case.operation.label, response.text[:300])
    if semantic and response.status_code == 422 and case.meta is not None and \
            case.meta.generation.mode.is_positive:
        error = response.json()["error"]
        assert not error.startswith(REQUEST_SCHEMA), (case.operation.label, error)
        assert "\n" not in error
