"""Study data a reviewer can trust, through the app: hidden draws from 128 secret bits that never
reach the page, the server's clock on passive answers, paced active training, a recruitment id entering
twice, exclusion and withdrawal in the export."""

from __future__ import annotations

import csv
import io
import json
import re
import zipfile

import numpy as np
import pytest
from fastapi.testclient import TestClient

from app.study import runner as runner_module
from app.study.draws import draw_key
from app.study.protocol import load_protocol
from app.study.steps.active import start_region
from sim.episode import Episode
from sim.scenario import load_scenario
from strategies.stimuli import CueValidityTable, draw_trial
from testkit.study_flow import pass_device_check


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


class Bodies:
    """Every response body a participant's client received."""

    def __init__(self, client: TestClient) -> None:
        self.client, self.texts = client, []

    def post(self, path: str, **kw):
        r = self.client.post(path, **kw)
        self.texts.append(r.text)
        return r

    def get(self, path: str, **kw):
        r = self.client.get(path, **kw)
        self.texts.append(r.text)
        return r


def browser(client) -> TestClient:
    """Another browser on the same app (a client of its own, with its own cookies)."""
    return TestClient(client.app)


def past_checks(client, view, study="demo"):
    """Through the device check and attention checks (the demo has both) to the next other step."""
    while view["kind"] in ("device", "attention"):
        if view["kind"] == "device":
            r = pass_device_check(client, view, study)
            view = r.json()["view"]
        else:
            r = client.post(f"/api/study/{study}/attention", json={"step": view["step"], "option": 0})
            view = r.json()
        assert r.status_code == 200, r.text
    return view


def enter(client, study="demo", pid="PROLIFIC-1"):
    r = client.post(f"/api/study/{study}/enter", json={"pid": pid, "consent": True})
    assert r.status_code == 200, r.text
    return past_checks(client, r.json(), study)


DEMO_INSTRUCTIONS = next(i for i, s in enumerate(load_protocol("demo").steps) if s.kind == "instructions")
DEMO_ACTIVE = next(i for i, s in enumerate(load_protocol("demo").steps) if s.kind == "active")


def answer(client, trial, study="demo", response="left", rt_ms=300.0, timed_out=False):
    body = {"id": trial["id"], "response": response, "rt_ms": rt_ms, "timed_out": timed_out}
    r = client.post(f"/api/study/{study}/passive/answer", json=body)
    assert r.status_code == 200, r.text
    return r.json()


def the_participant(client, pid):
    return next(p for p in client.app.state.store.list_participants("demo") if p.external_pid == pid)


# -- 1. hidden truth from 128 secret bits ------------------------------------------------------------------


def test_passive_stimuli_come_from_all_128_secret_bits_are_stored_with_each_trial_and_never_sent(
    client, clock, monkeypatch
):
    # A and B share the low 64 bits of their secrets, A and C the high 64: a draw from 64 bits or fewer of
    # the secret would give two of them the same trials
    secrets_given = iter(["00" * 8 + "5a" * 8, "ff" * 8 + "5a" * 8, "00" * 8 + "a5" * 8])
    monkeypatch.setattr(runner_module, "new_secret", lambda: next(secrets_given))
    pairs, bodies = {}, {}
    for pid in ("PA-000001", "PB-000002", "PC-000003"):
        c = browser(client)
        b = bodies[pid] = Bodies(c)
        past_checks(c, b.post("/api/study/demo/enter", json={"pid": pid, "consent": True}).json())
        b.post("/api/study/demo/advance", json={"step": DEMO_INSTRUCTIONS}).raise_for_status()
        shown = []
        for _ in range(6):
            trial = b.post("/api/study/demo/passive/next").json()
            shown.append((tuple(trial["left"]), tuple(trial["right"])))
            clock.ms += 400
            b.post(
                "/api/study/demo/passive/answer",
                json={"id": trial["id"], "response": "left", "rt_ms": 350.0, "timed_out": False},
            ).raise_for_status()
        pairs[pid] = shown
    assert pairs["PA-000001"] != pairs["PB-000002"] and pairs["PA-000001"] != pairs["PC-000003"]
    store = client.app.state.store
    table = CueValidityTable()
    for pid in pairs:
        p = the_participant(client, pid)
        assert "seed" not in p.progress and re.fullmatch(r"[0-9a-f]{32}", p.progress["secret"])
        trials = store.passive_trials(p.progress["session_id"])
        assert len(trials) == 6
        for t in trials:
            # each trial's key: 128 bits, and it alone redraws the trial's pair (the export says how)
            assert re.fullmatch(r"[0-9a-f]{32}", t.draw)
            again = draw_trial(
                table,
                phase=t.phase,
                block=1,
                trial=t.trial,
                left_is_treasure=t.correct_side == "left",
                deadline_ms=int(t.deadline_ms),
                feedback=t.feedback,
                rng=np.random.default_rng(np.random.SeedSequence(int(t.draw, 16))),
            )
            assert (again.left, again.right) == (t.left_cues, t.right_cues)
        sent = "\n".join(bodies[pid].texts)
        assert p.progress["secret"] not in sent
        assert not any(t.draw in sent for t in trials)
        assert "correct_side" not in sent and '"draw"' not in sent


def test_a_hunts_world_and_start_come_from_a_128_bit_seed_that_replays_it_and_is_never_sent(
    any_db_client, clock
):
    client = any_db_client  # SQLite, and PostgreSQL when TREASUREHUNT_TEST_POSTGRES_URL is set
    b = Bodies(client)
    view = b.post("/api/study/demo/enter", json={"pid": "PH-000001", "consent": True}).json()
    while view["kind"] != "active":
        if view["kind"] in ("device", "attention"):
            view = past_checks(client, view)
        elif view["kind"] == "instructions":
            view = b.post("/api/study/demo/advance", json={"step": view["step"]}).json()
        elif view["kind"] == "passive":
            trial = b.post("/api/study/demo/passive/next").json()
            clock.ms += 400
            answer(client, trial)
            view = b.get("/api/study/demo/view").json()
        else:
            clock.ms += 10_000  # each example's time on screen
            view = b.post(
                "/api/study/demo/advance", json={"step": view["step"], "trial": view["trial"]}
            ).json()
    b.post("/api/study/demo/active/start").raise_for_status()
    b.post("/api/study/demo/resume").raise_for_status()  # a reload stops the hunt: its log is complete
    p = the_participant(client, "PH-000001")
    store = client.app.state.store
    (episode,) = store.session_detail(p.progress["session_id"]).episodes
    (log,) = store.episode_logs(p.progress["session_id"])
    seed = log.header["seed"]
    assert episode.seed == seed and seed.bit_length() > 64  # kept whole by the store (SQLite: as 0x…)
    assert seed == int(draw_key(p.progress["secret"], f"hunt/{DEMO_ACTIVE}/0/0"), 16)
    # the header says which trial and attempt it is (the export's study_step, study_trial, attempt)
    assert log.header["study_trial"] == {"step": DEMO_ACTIVE, "trial": 0, "attempt": 0}
    # the world, its truth and the start pose redrawn from the stored seed and the protocol's start region
    step = load_protocol("demo").steps[DEMO_ACTIVE]
    region = start_region(step)
    scenario = load_scenario("human-study")
    import dataclasses

    again = Episode(dataclasses.replace(scenario, start_region=region), "fog", seed)
    again.reset()
    assert [list(again.start_pose)] == [log.header["start_pose"]]
    assert tuple(log.header["start_pose"]) != scenario.start_pose  # drawn, not the scenario's public start
    classes = scenario.model.class_variable.values
    assert [classes[t.class_index] for t in again.truth] == [t["class"] for t in log.header["targets"]]
    sent = "\n".join(b.texts)
    assert str(seed) not in sent and p.progress["secret"] not in sent and hex(seed)[2:] not in sent


def test_each_hunt_starts_at_its_own_drawn_pose_inside_the_protocols_region(client, admin_headers):
    document = load_protocol("demo").to_document()
    document["id"] = "region"
    document["steps"][DEMO_ACTIVE]["start_region"] = {"box_m": [6.8, 1.0, 9.5, 4.0], "theta_deg": [0, 90]}
    r = client.post(
        "/api/studies",
        headers=admin_headers,
        data={"study_id": "region"},
        files={"file": ("r.json", json.dumps(document).encode())},
    )
    assert r.status_code == 201, r.text
    runner, store = client.app.state.study_runner, client.app.state.store
    poses = set()
    for i in range(4):
        p, _ = runner.enter("region", f"R-{i:06d}", True)
        progress = dict(p.progress, step=DEMO_ACTIVE, trial=0)
        store.update_participant(p.id, progress=progress)
        spec = runner.active_trial(store.get_participant(p.id))
        episode = Episode(
            dataclasses_replace(load_scenario("human-study"), spec.start_region), "fog", spec.seed
        )
        episode.reset()
        x, y, theta = episode.start_pose
        assert 6.8 <= x <= 9.5 and 1.0 <= y <= 4.0 and 0 <= theta <= np.pi / 2
        poses.add(episode.start_pose)
    assert len(poses) == 4
    bad = dict(document, id="bad-region")
    bad["steps"] = list(document["steps"])
    bad["steps"][DEMO_ACTIVE] = dict(
        document["steps"][DEMO_ACTIVE], start_region={"box_m": [4.2, 4.2, 4.8, 4.8]}
    )  # inside wall-4
    r = client.post(
        "/api/studies", headers=admin_headers, files={"file": ("b.json", json.dumps(bad).encode())}
    )
    assert r.status_code == 422 and f"steps.{DEMO_ACTIVE}.start_region" in r.text


def dataclasses_replace(scenario, region):
    import dataclasses

    return dataclasses.replace(scenario, start_region=region)


# -- 2. the server's clock ---------------------------------------------------------------------------------


def test_an_answer_received_after_deadline_and_allowance_is_stored_as_timed_out_and_flagged(
    client, clock, admin_headers
):
    enter(client)
    client.post("/api/study/demo/advance", json={"step": DEMO_INSTRUCTIONS})
    trial = client.post("/api/study/demo/passive/next").json()
    assert trial["deadline_ms"] == 2000
    clock.ms += 4000  # the answer arrives 4 s after the trial was issued, claiming a fast in-time answer
    ack = answer(client, trial, rt_ms=250.0)
    assert ack["timed_out"] is True and ack["correct"] is None
    on_time = client.post("/api/study/demo/passive/next").json()
    clock.ms += 2000 + 250  # exactly the deadline plus the network allowance: still in time
    assert answer(client, on_time, rt_ms=1900.0)["timed_out"] is False
    too_fast = client.post("/api/study/demo/passive/next").json()
    clock.ms += 300
    answer(client, too_fast, rt_ms=900.0)  # an RT longer than the server's whole interval
    p = the_participant(client, "PROLIFIC-1")
    late, kept, fast = client.app.state.store.passive_trials(p.progress["session_id"])
    assert late.id == trial["id"] and late.timed_out and late.late and late.response is None
    assert late.client_response == "left" and late.rt_ms == 250.0 and late.server_ms == 4000.0
    assert late.rt_flag == "rt_below_server_interval"
    assert not kept.late and not kept.timed_out and kept.response == "left" and kept.server_ms == 2250.0
    assert kept.rt_flag == "rt_below_server_interval"  # 350 ms unaccounted for > 250 ms allowance
    assert fast.rt_flag == "rt_above_server_interval" and not fast.late and fast.server_ms == 300.0

    zipped = zipfile.ZipFile(
        io.BytesIO(client.get("/api/studies/demo/export.zip", headers=admin_headers).content)
    )
    (table,) = [n for n in zipped.namelist() if n.endswith("csv/passive_trials.csv")]
    rows = {r["id"]: r for r in csv.DictReader(io.StringIO(zipped.read(table).decode()))}
    row = rows[trial["id"]]
    assert (row["timed_out"], row["late"], row["client_response"], row["rt_ms"], row["server_ms"]) == (
        "true",
        "true",
        "left",
        "250.0",
        "4000.0",
    )
    assert row["rt_flag"] == "rt_below_server_interval" and row["issued_at"] and row["received_at"]
    (data,) = [n for n in zipped.namelist() if "task-passive" in n]
    psy = list(csv.DictReader(io.StringIO(zipped.read(data).decode())))
    assert [r["late"] for r in psy] == ["true", "false", "false"] and psy[0]["server_ms"] == "4000.0"
    manifest = json.loads(zipped.read(next(n for n in zipped.namelist() if n.endswith("manifest.json"))))
    assert "BLAKE2b" in manifest["hidden_draws"]["key"] and "128-bit" in manifest["hidden_draws"]["secret"]


# -- 7. active-training pacing -------------------------------------------------------------------------------


def test_active_training_refuses_an_item_passed_before_its_time_naming_the_wait(client, clock):
    view = enter(client)
    view = client.post("/api/study/demo/advance", json={"step": view["step"]}).json()
    while view["kind"] == "passive":
        trial = client.post("/api/study/demo/passive/next").json()
        clock.ms += 400
        answer(client, trial)
        view = client.get("/api/study/demo/view").json()
    view = past_checks(client, view)
    view = client.post("/api/study/demo/advance", json={"step": view["step"]}).json()
    assert view["kind"] == "active_training" and view["trial"] == 0
    shown_ms = 3 * view["feature_ms"] + view["class_ms"]  # human-study's three features, then the class
    assert shown_ms == 2800
    r = client.post("/api/study/demo/advance", json={"step": view["step"], "trial": 0})
    assert r.status_code == 425 and "advance in 2800 ms" in r.json()["detail"]
    assert r.headers["Retry-After-Ms"] == "2800" and r.headers["Retry-After"] == "3"
    clock.ms += 2000
    r = client.post("/api/study/demo/advance", json={"step": view["step"], "trial": 0})
    assert r.status_code == 425 and "advance in 800 ms" in r.json()["detail"]
    clock.ms += 800
    r = client.post("/api/study/demo/advance", json={"step": view["step"], "trial": 0})
    assert r.status_code == 200 and r.json()["trial"] == 1
    # the next item's clock starts when it became current
    r = client.post("/api/study/demo/advance", json={"step": view["step"], "trial": 1})
    assert r.status_code == 425 and "advance in 2800 ms" in r.json()["detail"]


# -- 5. participation ----------------------------------------------------------------------------------------


def test_a_recruitment_id_entering_again_from_a_fresh_browser_resumes_the_same_participant(client, clock):
    enter(client, pid="PROLIFIC-77")
    client.post("/api/study/demo/advance", json={"step": DEMO_INSTRUCTIONS})
    shown = client.post("/api/study/demo/passive/next").json()
    fresh = browser(client)
    view = enter(fresh, pid="PROLIFIC-77")
    assert view["kind"] == "passive" and view["trial"] == 0  # where the first browser was
    people = client.app.state.store.list_participants("demo")
    assert len(people) == 1  # never a second participant
    again = fresh.post("/api/study/demo/passive/next").json()
    assert again["id"] != shown["id"]  # the trial the first browser showed was interrupted
    assert client.get("/api/study/demo/view").status_code == 401  # the first browser's session is over
    (interrupted,) = client.app.state.store.passive_trials(people[0].progress["session_id"])
    assert interrupted.id == shown["id"] and interrupted.interrupted
    other = browser(client)
    enter(other, pid="PROLIFIC-78")  # another id is another participant
    assert len(client.app.state.store.list_participants("demo")) == 2


def test_a_protocol_that_refuses_a_repeated_recruitment_id_says_so_and_enrols_nobody(client, admin_headers):
    document = load_protocol("demo").to_document()
    document["id"], document["on_repeat_pid"] = "strict", "refuse"
    r = client.post(
        "/api/studies",
        headers=admin_headers,
        data={"study_id": "strict"},
        files={"file": ("s.json", json.dumps(document).encode())},
    )
    assert r.status_code == 201, r.text
    enter(client, study="strict", pid="SONA-1234")
    fresh = browser(client)
    r = fresh.post("/api/study/strict/enter", json={"pid": "SONA-1234", "consent": True})
    assert r.status_code == 409 and "already started the study" in r.json()["detail"]
    assert "treasurehunt_p_strict" not in fresh.cookies
    assert len(client.app.state.store.list_participants("strict")) == 1
    assert client.get("/api/study/strict/view").status_code == 200  # the first browser goes on


# -- exclusion and withdrawal --------------------------------------------------------------------------------


def test_an_excluded_participant_is_left_out_of_the_export_and_a_withdrawn_ones_data_are_deleted(
    any_db_client, clock, admin_headers
):
    client = any_db_client  # SQLite, and PostgreSQL when TREASUREHUNT_TEST_POSTGRES_URL is set
    ids, cookies = {}, {}
    for pid in ("KEEP-000001", "EXCL-000002", "GONE-000003"):
        c = browser(client)
        enter(c, pid=pid)
        c.post("/api/study/demo/advance", json={"step": DEMO_INSTRUCTIONS})
        for _ in range(2):
            trial = c.post("/api/study/demo/passive/next").json()
            clock.ms += 400
            answer(c, trial)
        ids[pid], cookies[pid] = the_participant(client, pid), dict(c.cookies)
    keep, excl, gone = (ids[k] for k in ("KEEP-000001", "EXCL-000002", "GONE-000003"))
    url = "/api/studies/demo/participants/{}/{}"
    body = {"by": "Dr. Example", "reason": "failed the attention check"}
    assert client.post(url.format(excl.id, "exclude"), json=body).status_code == 401  # the token is needed
    r = client.post(url.format(excl.id, "exclude"), json=body, headers=admin_headers)
    assert r.status_code == 200 and r.json()["excluded"]["by"] == "Dr. Example"
    assert (
        client.post(url.format(gone.id, "delete"), json={"by": "x"}, headers=admin_headers).status_code == 422
    )
    withdrawal = {"by": "Dr. Example", "reason": "withdrew consent by e-mail"}
    r = client.post(url.format(gone.id, "delete"), json=withdrawal, headers=admin_headers)
    assert r.status_code == 200 and r.json()["deleted"]["reason"] == "withdrew consent by e-mail"
    # a watch run that replayed the withdrawn participant goes with their data
    store = client.app.state.store
    replay = store.create_session("watch", "replay", {"replay_of": gone.progress["session_id"]})
    store.delete_participant_data(gone.id, by="again", reason="again")  # already deleted: unchanged
    assert replay in {s.id for s in store.list_sessions()}
    store2 = store.get_participant(gone.id)
    assert store2.deleted_by == "Dr. Example"

    listed = {p["id"]: p for p in client.get("/api/studies/demo/participants", headers=admin_headers).json()}
    assert listed[excl.id]["excluded"]["reason"] == "failed the attention check"
    assert listed[gone.id]["deleted"]["at"] and listed[gone.id]["pid"] is None
    with pytest.raises(KeyError):
        store.passive_trials(gone.progress["session_id"])
    assert store.participant_by_pid("demo", "GONE-000003") is None
    c = browser(client)
    c.cookies.update(cookies["GONE-000003"])
    assert c.get("/api/study/demo/view").status_code == 401

    zipped = zipfile.ZipFile(
        io.BytesIO(client.get("/api/studies/demo/export.zip", headers=admin_headers).content)
    )
    names = zipped.namelist()
    text = {n: zipped.read(n).decode() for n in names if not n.endswith("/")}
    participants = list(
        csv.DictReader(io.StringIO(next(v for k, v in text.items() if k.endswith("participants.csv"))))
    )
    assert {r["id"]: r["excluded_by"] for r in participants} == {keep.id: "", excl.id: "Dr. Example"}
    for name, body_text in text.items():
        assert gone.id not in body_text and gone.progress["session_id"] not in body_text, name
        if not name.endswith(("participants.csv", "manifest.json")):
            assert excl.id not in body_text and excl.progress["session_id"] not in body_text, name
    trials = list(
        csv.DictReader(io.StringIO(next(v for k, v in text.items() if k.endswith("passive_trials.csv"))))
    )
    assert {r["session_id"] for r in trials} == {keep.progress["session_id"]} and len(trials) == 2
    assert [n for n in names if "task-passive" in n] and all(keep.id in n for n in names if "subject-" in n)
    manifest = json.loads(next(v for k, v in text.items() if k.endswith("manifest.json")))
    assert (
        manifest["counts"]["excluded_participants"] == 1 and manifest["counts"]["deleted_participants"] == 1
    )
    assert (
        manifest["excluded"][0]["participant"] == excl.id and manifest["excluded"][0]["by"] == "Dr. Example"
    )


def test_deleting_a_participant_deletes_the_replays_of_their_sessions(client, clock, admin_headers):
    enter(client, pid="GONE-000009")
    p = the_participant(client, "GONE-000009")
    store = client.app.state.store
    replay = store.create_session("watch", "replay", {"replay_of": p.progress["session_id"]})
    other = store.create_session("watch", "another run", {"replay_of": "0" * 32})
    r = client.post(
        f"/api/studies/demo/participants/{p.id}/delete",
        json={"by": "Dr. Example", "reason": "withdrew"},
        headers=admin_headers,
    )
    assert r.status_code == 200
    left = {s.id for s in store.list_sessions()}
    assert replay not in left and p.progress["session_id"] not in left and other in left
