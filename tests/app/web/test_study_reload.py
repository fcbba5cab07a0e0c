"""A participant who reloads the page on every passive test trial, hoping for a fresh look at the answer or
more time: the repeat shows the very pair seen before with only what was left of its deadline, a reload
that outlasts the deadline leaves the trial timed out, and the export counts the reloads and warns."""

from __future__ import annotations

import csv
import io
import json
import zipfile

import pytest

from app.study import runner as runner_module
from app.study.protocol import load_protocol
from testkit.study_flow import pass_device_check

DEMO = load_protocol("demo")
TEST_STEP = next(i for i, s in enumerate(DEMO.steps) if s.kind == "passive" and s.phase == "test")
ALLOWANCE_MS = DEMO.network_allowance_ms


class Clock:
    """The runner's wall clock, moved by the test (no test waits)."""

    def __init__(self) -> None:
        self.ms = 1.8e12

    def __call__(self) -> float:
        return self.ms


@pytest.fixture
def clock(monkeypatch) -> Clock:
    c = Clock()
    monkeypatch.setattr(runner_module, "_now_ms", c)
    return c


def to_the_test_block(client, clock, study="demo", pid="RELOADER-1"):
    """Enter, pass the device check, and play the training block honestly: the test block's view."""
    r = client.post(f"/api/study/{study}/enter", json={"pid": pid, "consent": True})
    assert r.status_code == 200, r.text
    view = pass_device_check(client, r.json(), study).json()["view"]
    view = client.post(f"/api/study/{study}/advance", json={"step": view["step"]}).json()
    while view["step"] < TEST_STEP:
        trial = client.post(f"/api/study/{study}/passive/next").json()
        clock.ms += 300
        send(client, trial, study=study)
        view = client.get(f"/api/study/{study}/view").json()
    assert view["kind"] == "passive" and view["phase"] == "test"
    return view


def send(client, trial, study="demo", rt_ms=250.0):
    body = {"id": trial["id"], "response": "left", "rt_ms": rt_ms, "timed_out": False}
    r = client.post(f"/api/study/{study}/passive/answer", json=body)
    assert r.status_code == 200, r.text
    return r.json()


def stored(client, study="demo"):
    (p,) = client.app.state.store.list_participants(study)
    return client.app.state.store.passive_trials(p.progress["session_id"])


def test_reloading_on_every_test_trial_shows_the_same_pair_and_no_more_time(client, clock, admin_headers):
    view = to_the_test_block(client, clock)
    full_ms = view["deadline_ms"]
    for k in range(view["n_trials"]):
        first = client.post("/api/study/demo/passive/next").json()
        assert first["deadline_ms"] == full_ms
        seen = [first]
        for _ in range(3):  # three quick reloads, each 100 ms into what is left
            clock.ms += 100
            client.post("/api/study/demo/resume").raise_for_status()
            seen.append(client.post("/api/study/demo/passive/next").json())
        # the same pair every time: nothing to sum over reloads
        assert {(tuple(s["left"]), tuple(s["right"])) for s in seen} == {
            (tuple(first["left"]), tuple(first["right"]))
        }
        assert len({s["id"] for s in seen}) == 4 and {s["trial"] for s in seen} == {first["trial"]}
        # the deadline runs from the first showing: 100 ms less after each reload
        assert [s["deadline_ms"] for s in seen] == [full_ms - 100 * i for i in range(4)]
        if k % 2 == 0:
            # answering in time by the first showing's clock is stored as answered
            clock.ms += 50
            assert send(client, seen[-1])["timed_out"] is False
        else:
            # the page's own timer had more: late by the first showing's clock, stored timed out
            clock.ms += full_ms - 300 + ALLOWANCE_MS + 1
            assert send(client, seen[-1], rt_ms=10.0)["timed_out"] is True
    rows = [t for t in stored(client) if t.phase == "test"]
    cut = [t for t in rows if t.interrupted]
    answered = [t for t in rows if not t.interrupted]
    assert len(cut) == 3 * view["n_trials"] and len(answered) == view["n_trials"]
    for t in answered:  # every attempt at a trial: the first attempt's key and pair
        mine = [c for c in cut if (c.block, c.trial) == (t.block, t.trial)]
        assert {c.draw for c in mine} == {t.draw} and {(c.left_cues, c.right_cues) for c in mine} == {
            (t.left_cues, t.right_cues)
        }
    assert [t.timed_out for t in answered] == [k % 2 == 1 for k in range(view["n_trials"])]
    assert all(t.late for t in answered if t.timed_out)

    zipped = zipfile.ZipFile(
        io.BytesIO(client.get("/api/studies/demo/export.zip", headers=admin_headers).content)
    )
    (table,) = [n for n in zipped.namelist() if n.endswith("csv/participants.csv")]
    (row,) = csv.DictReader(io.StringIO(zipped.read(table).decode()))
    assert row["interruptions"] == str(3 * view["n_trials"])
    manifest = json.loads(zipped.read(next(n for n in zipped.namelist() if n.endswith("manifest.json"))))
    (warning,) = [w for w in manifest["warnings"] if "interruptions" in w]
    assert row["id"] in warning and f"{3 * view['n_trials']} interruptions" in warning
    assert "max_interruptions (3)" in warning  # the demo keeps the default


def test_a_reload_that_outlasts_the_deadline_leaves_the_trial_timed_out_and_moves_on(client, clock):
    view = to_the_test_block(client, clock)
    shown = client.post("/api/study/demo/passive/next").json()
    clock.ms += view["deadline_ms"]  # the deadline ran out while the page reloaded
    after = client.post("/api/study/demo/resume").json()
    assert after["trial"] == shown["trial"] + 1
    nxt = client.post("/api/study/demo/passive/next").json()
    assert nxt["trial"] == shown["trial"] + 1 and nxt["deadline_ms"] == view["deadline_ms"]
    cut, timed_out = stored(client)[-2:]
    assert cut.id == shown["id"] and cut.interrupted and cut.response is None
    assert timed_out.timed_out and not timed_out.interrupted and timed_out.response is None
    assert (timed_out.block, timed_out.trial, timed_out.draw) == (cut.block, cut.trial, cut.draw)
    assert timed_out.server_ms == view["deadline_ms"]


def test_a_protocol_sets_the_interruptions_a_participant_may_have_before_the_export_warns(
    client, clock, admin_headers
):
    document = DEMO.to_document() | {"id": "lenient", "max_interruptions": 1}
    r = client.post(
        "/api/studies",
        headers=admin_headers,
        data={"study_id": "lenient"},
        files={"file": ("s.json", json.dumps(document).encode())},
    )
    assert r.status_code == 201, r.text
    to_the_test_block(client, clock, study="lenient")

    def export_warnings():
        zipped = zipfile.ZipFile(
            io.BytesIO(client.get("/api/studies/lenient/export.zip", headers=admin_headers).content)
        )
        manifest = next(n for n in zipped.namelist() if n.endswith("manifest.json"))
        return [w for w in json.loads(zipped.read(manifest))["warnings"] if "interruptions" in w]

    client.post("/api/study/lenient/passive/next")
    client.post("/api/study/lenient/resume").raise_for_status()
    assert export_warnings() == []  # one interruption: at the threshold, no warning
    client.post("/api/study/lenient/passive/next")
    client.post("/api/study/lenient/resume").raise_for_status()
    (warning,) = export_warnings()
    assert "2 interruptions" in warning and "max_interruptions (1)" in warning
