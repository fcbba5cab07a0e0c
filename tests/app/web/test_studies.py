"""The experimenter's study list (app/web/studies.py) with a study whose stored protocol cannot be read (a
document from another version, or written to the store by hand): it is listed with why, the others stay
listed, and its participants' page says what is wrong instead of a 500."""

from __future__ import annotations


def test_an_unreadable_protocol_is_listed_with_why_and_hides_no_other_study(client, admin_headers):
    store = client.app.state.store
    odd = store.create_study("hand-made", {"id": "paper"})
    r = client.get("/api/studies", headers=admin_headers)
    assert r.status_code == 200, r.text
    rows = {s["id"]: s for s in r.json()}
    assert "demo" in rows and rows["demo"]["protocol"] == "demo"
    assert rows[odd]["protocol"].startswith("unreadable: ") and "format" in rows[odd]["protocol"]
    r = client.get(f"/api/studies/{odd}/participants", headers=admin_headers)
    assert r.status_code == 409 and "cannot be read" in r.text and "format" in r.text
