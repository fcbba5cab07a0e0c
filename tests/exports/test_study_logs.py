"""`app.exports.study_logs`: the participants a fit of `study:ID` reads are the ones the study export
writes (excluded, deleted and pilot participants left out, pilots on request), with each episode's and
passive log's label, from the store and from the export's folder alike."""

from __future__ import annotations

import pytest

from app.exports.study import export_study
from app.exports.study_logs import export_logs, study_logs
from app.store import UnknownStudy
from sim.episode import Episode
from sim.log import MemoryLog
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.registry import make_strategy
from tests.exports.test_study import participant_session, trial


@pytest.fixture(scope="module")
def keyboard_logs() -> dict[str, list[dict]]:
    """One short episode per condition, its header saying a keyboard drove it (stopped at 60 steps)."""
    logs = {}
    for condition in ("none", "money", "fog"):
        memory = MemoryLog()
        run_episode(
            Episode(load_scenario("lab-1"), condition, 3), make_strategy("script"), log=memory, max_steps=60
        )
        memory.rows[0]["agent"] = {"name": "keyboard", "params": {}}
        logs[condition] = memory.rows
    return logs


def test_the_included_participants_with_their_labels_from_the_store_and_the_export(
    store, keyboard_logs, tmp_path
):
    study = store.create_study("s")
    a, a_session = participant_session(
        store,
        study,
        "pid-a",
        "g1",
        [trial(0, "test", "a")],
        [(0, keyboard_logs["none"]), (1, keyboard_logs["fog"])],
    )
    b, _ = participant_session(
        store, study, "pid-b", "g2", [trial(0, "test", "b")], [(0, keyboard_logs["money"])]
    )
    gone, _ = participant_session(
        store, study, "pid-c", "g1", [trial(0, "test", "c")], [(0, keyboard_logs["fog"])]
    )
    store.exclude_participant(b, by="me", reason="inattentive")
    store.delete_participant_data(gone, by="me", reason="withdrew")
    pilot = store.create_participant(study, group="g2", pilot=True)
    session = store.create_session("participant", "v", meta={"group": "g2"}, participant_id=pilot)
    sink = store.episode_sink(session, 0)
    for row in keyboard_logs["fog"]:
        sink.write(row)
    sink.close()
    store.create_session("import", "an import into the study, no participant", study_id=study)

    logs = study_logs(store, study)
    assert logs.participants == 1 and dict(logs.left_out) == {"excluded": 1, "deleted": 1, "pilot": 1}
    assert [
        (e.label.participant, e.label.session, e.label.group, e.label.episode, e.label.condition)
        for e in logs.episodes
    ] == [(a, a_session, "g1", 0, "none"), (a, a_session, "g1", 1, "fog")]
    assert all(e.end_reason == "stopped" and e.n_steps == 60 for e in logs.episodes)
    assert [(p.label.participant, p.label.group, len(p.log.trials)) for p in logs.passive] == [(a, "g1", 1)]
    with_pilot = study_logs(store, study, include_pilot=True)
    assert {e.label.participant for e in with_pilot.episodes} == {a, pilot}
    assert with_pilot.left_out["pilot"] == 0

    export_study(store, study, tmp_path / "export")
    exported = export_logs(tmp_path / "export")
    assert [f.label for f in exported.episodes] == [e.label for e in logs.episodes]
    assert [f.label for f in exported.passive] == [p.label for p in logs.passive]
    assert [f.path.read_text().splitlines() for f in exported.episodes] == [
        list(e.lines) for e in logs.episodes
    ]
    assert exported.participants == 1 and dict(exported.left_out) == dict(logs.left_out)


def test_an_unknown_study_and_a_folder_that_is_no_export_are_refused(store, tmp_path):
    with pytest.raises(UnknownStudy, match="unknown study 'nope'"):
        study_logs(store, "nope")
    with pytest.raises(ValueError, match="not a study export folder"):
        export_logs(tmp_path)
    (tmp_path / "manifest.json").write_text("{}")
    with pytest.raises(ValueError, match="not a study export manifest"):
        export_logs(tmp_path)
