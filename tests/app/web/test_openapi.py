"""The OpenAPI schema (/docs) documents each route's answer: a response model for JSON, a media type for a
file, and the error body of every refusal; the participant's step actions come from the step kinds."""

from __future__ import annotations

import pytest

from app.study.steps.registry import ACTIONS, PAGE_MODULES
from app.web.factory import create_app
from app.web.settings import Settings

DOWNLOADS = {
    "/api/sessions/{session_id}/log.jsonl": "application/x-ndjson",
    "/api/sessions/{session_id}/csv.zip": "application/zip",
    "/api/studies/{study_id}/export.zip": "application/zip",
    "/api/studies/{study_id}/results/{plot}.png": "image/png",
    "/api/studies/{study_id}/results/{plot}.svg": "image/svg+xml",
    "/api/studies/{study_id}/results/{plot}.csv": "text/csv",
    "/api/fits/{job_id}/files/{name}": "application/json",  # a fit's file, whatever it holds
}


@pytest.fixture(scope="module")
def schema() -> dict:
    return create_app(Settings(admin_token="openapi-test-token-0123456789")).openapi()


def _operations(schema: dict):
    for path, operations in schema["paths"].items():
        for method, operation in operations.items():
            yield path, method, operation


def test_every_answer_is_documented(schema):
    for path, method, operation in _operations(schema):
        responses = operation["responses"]
        ok = [code for code in responses if code.startswith("2")]
        assert len(ok) == 1, (method, path)
        content = responses[ok[0]].get("content")
        if ok[0] == "204":
            assert content is None
        elif path in DOWNLOADS:
            assert (
                list(content) == [DOWNLOADS[path]]
                and content[DOWNLOADS[path]]["schema"]["format"] == "binary"
            )
        else:
            body = content["application/json"]["schema"]
            assert "$ref" in body or "$ref" in body.get("items", {}) or "oneOf" in body, (method, path, body)
        error = responses["default"]["content"]["application/json"]["schema"]
        assert error == {"$ref": "#/components/schemas/Error"}, (method, path)


def test_the_view_is_documented_as_one_of_the_kinds_views(schema):
    view = schema["paths"]["/api/study/{study_id}/view"]["get"]["responses"]["200"]["content"][
        "application/json"
    ]
    mapping = view["schema"]["discriminator"]["mapping"]
    assert sorted(mapping) == sorted(PAGE_MODULES)
    components = schema["components"]["schemas"]
    assert components["DeviceView"]["properties"]["kind"]["const"] == "device"
    assert "answer" not in components["AttentionView"]["properties"]  # the right option stays on the server


def test_each_step_action_is_a_route_with_its_kinds_models(schema):
    for path, action in ACTIONS.items():
        operation = schema["paths"][f"/api/study/{{study_id}}/{path}"]["post"]
        if action.body is not None:
            body = operation["requestBody"]["content"]["application/json"]["schema"]
            assert body == {"$ref": f"#/components/schemas/{action.body.__name__}"}
        else:
            assert "requestBody" not in operation
        answer = operation["responses"]["200"]["content"]["application/json"]["schema"]
        name = "View" if action.response is None else action.response.__name__
        assert name in str(answer) or "discriminator" in answer, (path, answer)
