"""Schemathesis over the app's OpenAPI schema, against the real server (uvicorn on a loopback port, SQLite):
no generated request, with or without the experimenter token, is answered with a 5xx, and every answer is
one the schema documents: its status, its media type, its body's schema (the routes' response models, and
the error body of every refusal).

Bounded: `EXAMPLES` cases per operation (about 1,000 requests in all), ~60–90 s on the CI machine.
"""

from __future__ import annotations

import zlib

import pytest

schemathesis = pytest.importorskip("schemathesis")
from hypothesis import HealthCheck, settings  # noqa: E402
from schemathesis.checks import (  # noqa: E402
    content_type_conformance,
    not_a_server_error,
    response_schema_conformance,
    status_code_conformance,
)

from app.web.factory import create_app  # noqa: E402
from app.web.settings import Settings  # noqa: E402
from testkit.server import LiveServer  # noqa: E402

TOKEN = "schemathesis-experimenter-token-0123"
CHECKS = [not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance]
EXAMPLES = 30
# the schema of the app as served (create_app without starting it: the schema needs no store)
schema = schemathesis.openapi.from_dict(create_app(Settings(admin_token=TOKEN)).openapi())


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    data = tmp_path_factory.mktemp("schemathesis") / "data"
    live = LiveServer(Settings(data_dir=data, admin_token=TOKEN, max_runs=2)).start()
    yield live
    live.stop()


@schema.parametrize()
@settings(
    max_examples=EXAMPLES,
    deadline=None,
    derandomize=True,  # the same cases every run: a failure is reproducible
    suppress_health_check=list(HealthCheck),
)
def test_no_request_is_a_server_error(case, server):
    # odd examples carry the token, so the data endpoints are reached beyond their 401
    with_token = zlib.crc32(repr((case.path_parameters, case.query, case.body)).encode()) % 2
    headers = {"Authorization": f"Bearer {TOKEN}"} if with_token else {}
    response = case.call(base_url=server.url, headers=headers, timeout=30)
    assert response.status_code < 500, (
        f"{case.method} {case.formatted_path}: {response.status_code} {response.text[:300]}"
    )
    case.validate_response(response, checks=CHECKS)
