"""Importing the same file twice is refused by its bytes (a second import would be a second
session of the same data), unless asked for again."""

from __future__ import annotations

from sim.log import MemoryLog, dumps
from tests.app.store.helpers import run_lab1


def test_the_same_bytes_twice_is_a_409_naming_the_first_session(client, admin_headers):
    memory = MemoryLog()
    run_lab1(memory, max_steps=3)
    data = "".join(dumps(r) + "\n" for r in memory.rows).encode()
    r = client.post("/api/sessions/import", files={"file": ("a.jsonl", data)}, headers=admin_headers)
    assert r.status_code == 201
    [first] = r.json()["sessions"]
    r = client.post("/api/sessions/import", files={"file": ("b.jsonl", data)}, headers=admin_headers)
    assert r.status_code == 409 and f"as session {first}" in r.json()["detail"]
    assert [s["id"] for s in client.get("/api/sessions", headers=admin_headers).json()] == [first]
    r = client.post(
        "/api/sessions/import",
        files={"file": ("b.jsonl", data)},
        data={"allow_duplicate": "true"},
        headers=admin_headers,
    )
    assert r.status_code == 201 and r.json()["sessions"] != [first]
