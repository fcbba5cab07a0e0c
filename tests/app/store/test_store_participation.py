"""What the store keeps for participants: 128-bit seeds kept whole, the passive trials' server clock, and a
participant's exclusion and withdrawal (deleted data, the record kept), on both backends."""

from __future__ import annotations

import csv
import json
from datetime import UTC, datetime

import pytest
from sqlalchemy import create_engine, text
from sqlalchemy.exc import IntegrityError
from sqlalchemy.pool import NullPool

from app.exports.tables import export_csv
from app.store import Store, migrate
from sim.passive_log import PassiveTrialRecord
from tests.app.store.helpers import count_rows

SEED_128 = 2**127 + 987_654_321_123_456_789  # far beyond 64 bits, like a participant's hunt


def trial(trial_id: str, **kw) -> PassiveTrialRecord:
    fields = dict(
        id=trial_id,
        phase="test",
        block=1,
        trial=0,
        left_cues=(1, 0, 1, 0),
        right_cues=(0, 0, 1, 1),
        correct_side="left",
        response=None,
        rt_ms=250.0,
        deadline_ms=2000,
        timed_out=True,
        feedback=False,
    )
    return PassiveTrialRecord(**(fields | kw))


def test_a_128_bit_seed_is_kept_whole_through_the_sink_the_tables_and_an_import(
    store, episode_rows, tmp_path
):
    rows = [dict(episode_rows[0], seed=SEED_128), *episode_rows[1:5]]
    session_id = store.create_session("participant", "hunt")
    sink = store.episode_sink(session_id, 0)
    for row in rows:
        sink.write(row)
    sink.close()
    (episode,) = store.session_detail(session_id).episodes
    assert episode.seed == SEED_128 and store.episode_logs(session_id)[0].header["seed"] == SEED_128
    export_csv(store, tmp_path / "csv", [session_id])
    with open(tmp_path / "csv" / "episodes.csv", encoding="utf-8") as f:
        assert [r["seed"] for r in csv.DictReader(f)] == [str(SEED_128)]
    log = tmp_path / "hunt.jsonl"
    store.export_jsonl(session_id, log)
    (imported,) = store.import_jsonl(log)
    assert store.session_detail(imported).episodes[0].seed == SEED_128
    too_wide = tmp_path / "wide.jsonl"
    too_wide.write_text(json.dumps(dict(episode_rows[0], seed=2**128)) + "\n", encoding="utf-8")
    with pytest.raises(ValueError, match=r"is outside -2\^63 .. 2\^128"):
        store.import_jsonl(too_wide)


def test_a_passive_trial_keeps_the_servers_clock_and_its_draw(store):
    session_id = store.create_session("participant", "p")
    issued = datetime(2026, 12, 18, 5, 0, 0, tzinfo=UTC)
    received = datetime(2026, 12, 18, 5, 0, 4, tzinfo=UTC)
    late = trial(
        "t1",
        draw="ab" * 16,
        server_ms=4000.0,
        late=True,
        rt_flag="rt_below_server_interval",
        client_response="right",
    )
    assert store.add_passive_trial(session_id, late, issued_at=issued, received_at=received)
    (stored,) = store.passive_trials(session_id)
    assert stored == late
    with pytest.raises(ValueError, match="rt_flag"):
        trial("t2", rt_flag="fast")


def test_exclusion_keeps_the_data_and_a_withdrawal_deletes_it_keeping_the_record(store, db_url, episode_rows):
    study = store.create_study("s", {})
    ids = {}
    for name in ("keep", "gone"):
        pid = store.create_participant(study, external_pid=f"{name.upper()}-0001", group="g")
        session_id = store.create_session("participant", name, participant_id=pid)
        store.add_passive_trial(session_id, trial(f"{name}-t"))
        sink = store.episode_sink(session_id, 0)
        for row in episode_rows[:6]:
            sink.write(row)
        sink.close()
        store.update_participant(pid, progress={"session_id": session_id})
        ids[name] = pid, session_id
    replay = store.create_session("watch", "replay", {"replay_of": ids["gone"][1]})
    assert store.get_participant(ids["keep"][0]).last_seen_at is not None
    with pytest.raises(ValueError, match="reason"):
        store.exclude_participant(ids["keep"][0], by="Dr. A", reason=" ")
    excluded = store.exclude_participant(ids["keep"][0], by="Dr. A", reason="attention check")
    assert excluded.excluded and (excluded.excluded_by, excluded.excluded_reason) == (
        "Dr. A",
        "attention check",
    )
    assert store.exclude_participant(ids["keep"][0], by="Dr. B", reason="again").excluded_by == "Dr. A"
    assert len(store.passive_trials(ids["keep"][1])) == 1  # an exclusion deletes nothing

    steps_before = count_rows(db_url, "step_rows")
    gone = store.delete_participant_data(ids["gone"][0], by="Dr. A", reason="withdrew")
    assert gone.deleted and (gone.deleted_by, gone.deleted_reason) == ("Dr. A", "withdrew")
    assert gone.external_pid is None and gone.progress is None and gone.group is None
    assert gone.consented_at == store.get_participant(ids["gone"][0]).consented_at
    left = {s.id for s in store.list_sessions()}
    assert ids["gone"][1] not in left and replay not in left and ids["keep"][1] in left
    assert count_rows(db_url, "step_rows") == steps_before - 5  # its episode's five steps went with it
    assert count_rows(db_url, "passive_trials") == 1
    assert store.participant_by_pid(study, "GONE-0001") is None
    assert store.participant_by_pid(study, "KEEP-0001").id == ids["keep"][0]


def test_upgrading_a_sqlite_database_with_data_from_0003_keeps_every_row(tmp_path, episode_rows):
    url = f"sqlite:///{tmp_path / 'old.sqlite3'}"
    migrate.upgrade(url, "0003")
    engine = create_engine(url, poolclass=NullPool)
    now = "2026-12-18 05:00:00"
    with engine.begin() as conn:
        conn.exec_driver_sql("PRAGMA foreign_keys = ON")
        conn.execute(text("INSERT INTO studies VALUES ('s', 'S', '{}', 1, :t)"), {"t": now})
        conn.execute(
            text("INSERT INTO participants (id, study_id, created_at) VALUES ('p', 's', :t)"), {"t": now}
        )
        conn.execute(
            text("INSERT INTO sessions VALUES ('x', 'participant', 'l', :t, NULL, '{}', 's', 'p')"),
            {"t": now},
        )
        conn.execute(
            text(
                'INSERT INTO episodes (session_id, "index", scenario_id, condition, seed, agent_name, '
                "header_row, steps, created_at) VALUES ('x', 0, 'lab-1', 'fog', 7, 'a', :h, 1, :t)"
            ),
            {"h": json.dumps(episode_rows[0]), "t": now},
        )
        conn.execute(
            text("INSERT INTO step_rows VALUES (1, 0, 0.1, NULL, 0, 0.0, :r)"),
            {"r": json.dumps(episode_rows[1])},
        )
        conn.execute(
            text(
                "INSERT INTO passive_trials (id, session_id, phase, block, trial, left_cues, right_cues, "
                "correct_side, timed_out, feedback, created_at) "
                "VALUES ('t', 'x', 'test', 1, 0, '[1,0]', '[0,1]', 'left', 1, 0, :t)"
            ),
            {"t": now},
        )
    engine.dispose()
    with Store(url) as store:
        assert migrate.current_revision(url) == migrate.head_revision()
        assert store.session_detail("x").episodes[0].seed == 7
        (t,) = store.passive_trials("x")
        assert t.draw is None and not t.late and t.server_ms is None
        assert store.get_participant("p").excluded_at is None
    assert count_rows(url, "step_rows") == 1


def test_a_recruitment_id_is_kept_as_it_came_and_found_normalised(store):
    study = store.create_study("S")
    other = store.create_study("T")
    store.create_participant(other, external_pid="5f3a9c2b")  # another study's is another person
    p = store.create_participant(study, external_pid=" \u200b5F3A9C2B ")
    assert store.get_participant(p).external_pid == " \u200b5F3A9C2B "  # the experimenter sees what came
    for variant in ("5f3a9c2b", "5F3A9C2B", "5f3a9c2b\t", "\uff15f3a9c2b"):  # \uff15: a full-width 5
        assert store.participant_by_pid(study, variant).id == p, variant
    assert store.participant_by_pid(study, "5f3a9c2") is None
    store.create_participant(study, external_pid="  ")
    assert store.participant_by_pid(study, "  ") is None and store.participant_by_pid(study, None) is None


def test_upgrading_to_0009_keeps_events_and_the_database_takes_reentry_and_no_unknown_kind(db_url):
    migrate.upgrade(db_url, "0008")
    engine = create_engine(db_url, poolclass=NullPool)
    now = "2026-12-18 05:00:00"
    insert_event = text(
        "INSERT INTO participant_events (participant_id, kind, step, data, created_at) "
        "VALUES ('p', :kind, 1, '{}', :t)"
    )
    try:
        with engine.begin() as conn:
            conn.execute(text("INSERT INTO studies VALUES ('s', 'S', '{}', true, :t)"), {"t": now})
            conn.execute(
                text("INSERT INTO participants (id, study_id, created_at) VALUES ('p', 's', :t)"), {"t": now}
            )
            conn.execute(insert_event, {"kind": "device", "t": now})
        migrate.upgrade(db_url, "0009")
        with engine.begin() as conn:
            conn.execute(insert_event, {"kind": "reentry", "t": now})  # the app's check aside
        with pytest.raises(IntegrityError), engine.begin() as conn:
            conn.execute(insert_event, {"kind": "rerolled", "t": now})
        with engine.connect() as conn:
            kinds = sorted(conn.execute(text("SELECT kind FROM participant_events")).scalars())
        assert kinds == ["device", "reentry"]
        migrate.downgrade(db_url, "0008")  # reentry events go: the old constraint refuses them
        with engine.connect() as conn:
            assert list(conn.execute(text("SELECT kind FROM participant_events")).scalars()) == ["device"]
    finally:
        engine.dispose()
