"""One person, one record: a participant trying to re-roll their group. The demo assigns its two groups
balanced, so every second participant is in the other group: a re-roll that made a new record would land
there. Each attack ends with one record, and the attempts stored as `reentry` events."""

from __future__ import annotations

import csv
import io
import zipfile

import pytest
from fastapi.testclient import TestClient

from app.store import normalise_pid
from app.web.study import cookie_name

PROLIFIC_PID = "5f3a9c2b1d7e4a0012345678"


def browser(client) -> TestClient:
    """Another browser on the same app (its own cookies)."""
    return TestClient(client.app)


def enter(client, **body):
    r = client.post("/api/study/demo/enter", json={"consent": True, **body})
    assert r.status_code == 200, r.text
    return r.json()


def people(client):
    return client.app.state.store.list_participants("demo")


def reentries(client, participant_id):
    return client.app.state.store.participant_events(participant_id=participant_id, kind="reentry")


def test_the_same_prolific_pid_with_another_pid_upper_cased_or_padded_is_one_participant(
    any_db_client, admin_headers
):
    client = any_db_client  # SQLite, and PostgreSQL when TREASUREHUNT_TEST_POSTGRES_URL is set
    enter(client, pid=PROLIFIC_PID, recruitment={"PROLIFIC_PID": PROLIFIC_PID})
    (first,) = people(client)
    attempts = [
        {"pid": "someone-else", "recruitment": {"PROLIFIC_PID": PROLIFIC_PID}},  # another pid beside it
        {"pid": PROLIFIC_PID.upper(), "recruitment": {"PROLIFIC_PID": PROLIFIC_PID.upper()}},
        {"pid": PROLIFIC_PID + " ", "recruitment": {"PROLIFIC_PID": PROLIFIC_PID + " "}},
        {"recruitment": {"PROLIFIC_PID": "\u200b" + PROLIFIC_PID.upper() + "\t"}},  # zero-width, a tab
        {"pid": " " + PROLIFIC_PID.upper()},  # the pid alone, from a link without PROLIFIC_PID
    ]
    for body in attempts:
        view = enter(browser(client), **body)  # each from a fresh browser: no cookie to go by
        assert view["kind"] != "consent"
        (only,) = people(client)
        assert only.id == first.id and only.group == first.group, body
    assert first.external_pid == PROLIFIC_PID
    events = reentries(client, first.id)
    assert [e.data["by"] for e in events] == ["recruitment id"] * len(attempts)
    assert [e.data["outcome"] for e in events] == ["resumed"] * len(attempts)
    # what each attempt brought, next to their own id (never the ids: events are exported)
    assert [(e.data["pid"], e.data["PROLIFIC_PID"]) for e in events] == [
        ("other", "same"),
        ("variant", "variant"),
        ("variant", "variant"),
        ("none", "variant"),
        ("variant", "none"),
    ]
    for e in events:
        assert PROLIFIC_PID not in str(e.data).casefold() and "someone-else" not in str(e.data)
    # the export counts them per participant and holds none of the ids (its guard would refuse it)
    r = client.get("/api/studies/demo/export.zip", headers=admin_headers)
    assert r.status_code == 200, r.text
    zipped = zipfile.ZipFile(io.BytesIO(r.content))
    name = next(n for n in zipped.namelist() if n.endswith("participants.csv"))
    (row,) = csv.DictReader(io.StringIO(zipped.read(name).decode()))
    assert row["reentries"] == str(len(attempts))


def test_a_different_pid_from_the_same_browser_resumes_the_participant_it_holds(client):
    enter(client, pid="P-ONE")
    (first,) = people(client)
    for pid in ("P-TWO", None):
        view = enter(client, pid=pid)
        assert view["kind"] != "consent"
        (only,) = people(client)
        assert only.id == first.id and only.group == first.group and only.external_pid == "P-ONE"
    # a Prolific id brought later from the same browser re-rolls nothing either
    enter(client, recruitment={"PROLIFIC_PID": PROLIFIC_PID})
    assert len(people(client)) == 1
    events = reentries(client, first.id)
    assert [e.data["by"] for e in events] == ["browser"] * 3
    assert [(e.data["pid"], e.data["PROLIFIC_PID"]) for e in events] == [
        ("other", "none"),
        ("none", "none"),
        ("none", "other"),
    ]
    assert client.get("/api/study/demo/view").status_code == 200  # the new cookie works
    # another person on another browser is another participant, in the other group (the balance)
    enter(browser(client), pid="P-TWO")
    assert len(people(client)) == 2 and len({p.group for p in people(client)}) == 2


def test_consent_agreed_twice_without_a_pid_is_one_participant(client):
    enter(client)
    before = client.cookies.get(cookie_name("demo"))
    assert client.get("/api/study/demo").json()["entered"] is True  # what the page asks first
    view = enter(client)  # consent shown again (a stale page) and agreed again
    assert view["kind"] != "consent"
    (only,) = people(client)
    assert only.external_pid is None
    (event,) = reentries(client, only.id)
    assert event.data == {"by": "browser", "pid": "none", "PROLIFIC_PID": "none", "outcome": "resumed"}
    assert event.step == only.progress["step"]
    assert client.cookies.get(cookie_name("demo")) != before  # a new token, set on this browser
    assert client.get("/api/study/demo/view").status_code == 200


def test_a_refused_reentry_is_recorded_and_enrols_nobody(client, admin_headers):
    enter(client, pid="SONA-77")
    (p,) = people(client)
    client.app.state.store.exclude_participant(p.id, by="Dr. A", reason="attention check")
    for c, body in ((browser(client), {"pid": "sona-77 "}), (client, {"pid": "another"})):
        r = c.post("/api/study/demo/enter", json={"consent": True, **body})
        assert r.status_code == 409, r.text
    assert len(people(client)) == 1
    assert [(e.data["by"], e.data["outcome"]) for e in reentries(client, p.id)] == [
        ("recruitment id", "refused"),
        ("browser", "refused"),
    ]


def test_a_browser_on_a_protocol_that_refuses_repeated_ids_still_resumes_its_own_participant(
    client, admin_headers
):
    import json

    from app.study.protocol import load_protocol

    document = load_protocol("demo").to_document()
    document["id"], document["on_repeat_pid"] = "strict", "refuse"
    r = client.post(
        "/api/studies",
        headers=admin_headers,
        data={"study_id": "strict"},
        files={"file": ("s.json", json.dumps(document).encode())},
    )
    assert r.status_code == 201, r.text
    assert client.post("/api/study/strict/enter", json={"pid": "SONA-9", "consent": True}).status_code == 200
    # Back/Forward showed consent again and the person agreed: it is their browser, not another device
    assert client.post("/api/study/strict/enter", json={"pid": "SONA-9", "consent": True}).status_code == 200
    r = browser(client).post("/api/study/strict/enter", json={"pid": "Sona-9", "consent": True})
    assert r.status_code == 409 and "already started the study" in r.json()["detail"]
    (p,) = client.app.state.store.list_participants("strict")
    assert [e.data["outcome"] for e in reentries(client, p.id)] == ["resumed", "refused"]


@pytest.mark.parametrize(
    ("pid", "normalised"),
    [
        ("  5F3A9C ", "5f3a9c"),
        ("\uff30-1", "p-1"),  # a full-width P
        ("P\u200d-1\u200b", "p-1"),  # zero-width joiner and space
        ("Straße", "strasse"),  # case-folded, not only lower-cased
        ("   ", None),
        (None, None),
    ],
)
def test_recruitment_ids_are_normalised(pid, normalised):
    assert normalise_pid(pid) == normalised


def test_a_pid_that_normalises_to_nothing_is_no_identity(client):
    enter(client, pid="   ")
    enter(browser(client), pid="\u200b")
    assert [p.external_pid for p in people(client)] == [None, None]  # two browsers, two people
