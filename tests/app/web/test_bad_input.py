"""Bad input answers a 4xx naming what was wrong, never a 500, on SQLite and PostgreSQL.

Each case was a 500 before (IsADirectoryError, RecursionError, PostgreSQL's refusal of NUL, an integer
overflow, ...): the server wrote two tracebacks and reset the connection.
"""

from __future__ import annotations

import json

import pytest

from sim.log import MemoryLog, dumps
from tests.app.store.helpers import run_lab1

DEEP = 5000  # far past Python's recursion limit


@pytest.fixture(scope="module")
def log_rows() -> list[dict]:
    memory = MemoryLog()
    run_lab1(memory, max_steps=5)
    return memory.rows


def _lines(rows: list[dict]) -> bytes:
    return "".join(dumps(r) + "\n" for r in rows).encode()


def _protocol(**step) -> str:
    return json.dumps(
        {
            "format": "treasurehunt-protocol/1",
            "id": "bad",
            "name": "bad",
            "groups": [{"name": "g", "passive_test_deadline_ms": 500}],
            "steps": [
                {"kind": "consent", "text": "ok"},
                {"kind": "active", "name": "hunt", "conditions": [{"condition": "fog"}], **step},
            ],
        }
    )


# (what, method, path, request kwargs (of the log rows), needs the token, status, words in the detail)
CASES = [
    (
        "scenario .",
        "post",
        "/api/runs",
        lambda _: {"json": {"scenario": ".", "strategies": [{"name": "frontier"}]}},
        False,
        404,
        ["scenario", "'.'"],
    ),
    (
        "scenario empty",
        "post",
        "/api/runs",
        lambda _: {"json": {"scenario": "", "strategies": [{"name": "frontier"}]}},
        False,
        404,
        ["scenario", "''"],
    ),
    (
        "scenario ..",
        "post",
        "/api/runs",
        lambda _: {"json": {"scenario": "..", "strategies": [{"name": "frontier"}]}},
        False,
        404,
        ["scenario", "'..'"],
    ),
    (
        "scenario folder",
        "post",
        "/api/runs",
        lambda _: {"json": {"scenario": "app", "strategies": [{"name": "frontier"}]}},
        False,
        404,
        ["scenario", "'app'"],
    ),
    (
        "scenario upload nested",
        "post",
        "/api/uploads/scenario",
        lambda _: {"files": {"file": ("deep.json", b"[" * 100_000)}},
        False,
        422,
        ["deep.json", "nested too deeply"],
    ),
    (
        "pid with NUL",
        "post",
        "/api/study/demo/enter",
        lambda _: {"json": {"pid": "a\u0000b", "consent": True}},
        False,
        422,
        ["pid"],
    ),
    ("unknown kind", "get", "/api/sessions?kind=x", lambda _: {}, True, 422, ["kind", "'x'"]),
    (
        "offset past 2**63",
        "get",
        "/api/sessions?offset=9223372036854775808",
        lambda _: {},
        True,
        422,
        ["offset"],
    ),
    ("label with NUL", "get", "/api/sessions?label=%00", lambda _: {}, True, 422, ["label"]),
    (
        "study name with NUL",
        "post",
        "/api/studies",
        lambda _: {"data": {"protocol": "demo", "name": "a\u0000b"}},
        True,
        422,
        ["name", "NUL"],
    ),
    (
        "protocol nested JSON",
        "post",
        "/api/studies",
        lambda _: {"files": {"file": ("p.json", b"[" * DEEP + b"]" * DEEP)}},
        True,
        422,
        ["p.json", "nested too deeply"],
    ),
    (
        "protocol nested YAML",
        "post",
        "/api/studies",
        lambda _: {"files": {"file": ("p.yaml", b"- " * DEEP + b"x\n")}},
        True,
        422,
        ["p.yaml", "nested too deeply"],
    ),
    (
        "protocol scenario .",
        "post",
        "/api/studies",
        lambda _: {"files": {"file": ("p.json", _protocol(scenario=".").encode())}},
        True,
        422,
        ["steps.1.scenario", "unknown scenario '.'"],
    ),
    (
        "import J = 2**64",
        "post",
        "/api/sessions/import",
        lambda rows: {"files": {"file": ("j.jsonl", _lines([rows[0], {**rows[1], "J": 2**64}]))}},
        True,
        422,
        ["j.jsonl", "line 2", "'J'"],
    ),
    (
        "import nested row",
        "post",
        "/api/sessions/import",
        lambda rows: {"files": {"file": ("n.jsonl", _lines(rows[:2]) + b"[" * DEEP + b"]" * DEEP + b"\n")}},
        True,
        422,
        ["n.jsonl", "line 3", "nested too deeply"],
    ),
    (
        "import NUL in a field",
        "post",
        "/api/sessions/import",
        lambda rows: {
            "files": {
                "file": (
                    "z.jsonl",
                    _lines([{**rows[0], "agent": {**rows[0]["agent"], "name": "a\u0000"}}, *rows[1:]]),
                )
            }
        },
        True,
        422,
        ["z.jsonl", "line 1", "agent.name", "NUL"],
    ),
    (
        "import named ..",
        "post",
        "/api/sessions/import",
        lambda rows: {"files": {"file": ("..", _lines(rows))}},
        True,
        422,
        ["file name", "'..'"],
    ),
    (
        "import long name",
        "post",
        "/api/sessions/import",
        lambda rows: {"files": {"file": ("x" * 300 + ".jsonl", _lines(rows))}},
        True,
        422,
        ["file name", "306 bytes", "255"],
    ),
]


@pytest.mark.parametrize(
    ("method", "path", "kwargs", "token", "status", "words"),
    [c[1:] for c in CASES],
    ids=[c[0] for c in CASES],
)
def test_bad_input_is_a_4xx_naming_what_was_wrong(
    any_db_client, admin_headers, log_rows, method, path, kwargs, token, status, words
):
    headers = admin_headers if token else {}
    r = getattr(any_db_client, method)(path, headers=headers, **kwargs(log_rows))
    assert r.status_code == status, r.text
    detail = str(r.json()["detail"])
    for word in words:
        assert word in detail, (word, detail)
    # the server goes on serving (no reset connection, nothing half-stored)
    assert any_db_client.get("/api/catalog").status_code == 200
    if token:
        assert [s["kind"] for s in any_db_client.get("/api/sessions", headers=admin_headers).json()] == []


# -- protocol= names a shipped protocol, never a server file -------------------------------------------


def test_the_protocol_field_reads_no_server_file_and_says_nothing_of_one(
    client, admin_headers, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)  # the server's working directory holds a file the field could name
    (tmp_path / "secret.yaml").write_text("top-secret-line: [unclosed\n", encoding="utf-8")
    details = set()
    for protocol in (
        "secret.yaml",
        "missing.yaml",
        "../../etc/passwd",
        "/etc/hostname",
        "nope",
    ):
        r = client.post("/api/studies", data={"protocol": protocol}, headers=admin_headers)
        assert r.status_code == 422, r.text
        assert "top-secret" not in r.text
        details.add(r.json()["detail"])
    assert len(details) == 1  # the same answer for a file that exists, one that does not, and a bad name
    assert "paper, demo" in details.pop()
    assert (
        client.post(
            "/api/studies", data={"protocol": "demo", "study_id": "d2"}, headers=admin_headers
        ).status_code
        == 201
    )


def test_protocol_errors_never_quote_the_file(client, admin_headers):
    text = b"format: treasurehunt-protocol/1\nsteps: [\n  - kind: consent\n    text: top-secret-text: {\n"
    r = client.post("/api/studies", files={"file": ("p.yaml", text)}, headers=admin_headers)
    assert r.status_code == 422 and "top-secret" not in r.text and "line" in r.json()["detail"]
    for scenario in ("/etc/hostname", "/no/such/file.json", "../sim/scenarios/lab-1.json"):
        body = {
            "format": "treasurehunt-protocol/1",
            "id": "x",
            "name": "x",
            "groups": [{"name": "g", "passive_test_deadline_ms": 500}],
            "steps": [
                {"kind": "consent", "text": "ok"},
                {"kind": "active", "name": "a", "scenario": scenario, "conditions": [{"condition": "fog"}]},
            ],
        }
        r = client.post(
            "/api/studies", files={"file": ("p.json", json.dumps(body).encode())}, headers=admin_headers
        )
        assert r.status_code == 422 and r.json()["detail"].startswith(
            f"p.json: steps.1.scenario: unknown scenario {scenario!r}; shipped scenarios are"
        ), r.text
