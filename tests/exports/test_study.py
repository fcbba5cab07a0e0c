"""The per-study export (app/exports/study.py): CSV tables, a Psych-DS dataset, one JSON Lines log per
episode and per passive session; the participant's external id never leaves the store."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import re
from pathlib import Path

import pytest

from app.exports import study as study_export
from app.exports.psychds import ACTIVE_COLUMNS, HUNT_COLUMNS, PASSIVE_COLUMNS, KeywordLabels
from app.exports.study import PARTICIPANT_COLUMNS, PARTICIPANT_SUMMARY_COLUMNS, export_study
from app.exports.tables import EPISODE_COLUMNS, METRIC_COLUMNS, REALTIME_COLUMNS, TRIAL_COLUMNS
from app.store import PassiveTrialRecord, Store, UnknownStudy
from app.store.rows import read_jsonl
from sim.episode import Episode
from sim.log import MemoryLog, parse_rows, read_log
from sim.metrics import ETA_MIN_D_M, metrics_from_log
from sim.passive_log import read_passive_log
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.registry import make_strategy
from tests.app.store.test_store_cli import assert_one_line_error, cli

PIDS = {"a": "PROLIFIC5f3a9c2b1d7e", "b": "mturk-A1B2C3D4E5F6"}
CUES = [
    {"name": "colour", "values": ["blue", "orange"], "validity": 0.8},
    {"name": "shape", "values": ["cube", "sphere"], "validity": 0.65},
]
# Psych-DS: fileRegex of a data file; dataset_description's schema.org properties used here
FILE_REGEX = re.compile(r"([a-z]+-[a-zA-Z0-9]+)(_[a-z]+-[a-zA-Z0-9]+)*_data\.csv")
DESCRIPTION_KEYS = {
    "@context",
    "@type",
    "schemaVersion",
    "name",
    "description",
    "identifier",
    "keywords",
    "dateCreated",
    "variableMeasured",
}


@pytest.fixture(scope="module")
def keyboard_logs() -> dict[str, list[dict]]:
    """One short real episode per active condition, its header saying a keyboard drove it."""
    logs = {}
    for condition in ("none", "money", "fog"):
        memory = MemoryLog()
        episode = Episode(load_scenario("lab-1"), condition, 3)
        run_episode(episode, make_strategy("adaptive-switch"), log=memory, max_steps=60)
        memory.rows[0]["agent"] = {"name": "keyboard", "params": {}}
        logs[condition] = memory.rows
    return logs


def trial(i: int, phase: str, tag: str = "a", **kw) -> PassiveTrialRecord:
    values = dict(
        id=f"{tag}-{phase}-{i}",
        phase=phase,
        block=0 if phase == "training" else 1,
        trial=i,
        left_cues=(1, i % 2),
        right_cues=(0, 1),
        correct_side="left" if i % 3 else "right",
        response="left",
        rt_ms=400.0 + i,
        deadline_ms=None if phase == "training" else 750,
        timed_out=False,
        feedback=phase == "training",
    )
    values.update(kw)
    return PassiveTrialRecord(**values)


def participant_session(store: Store, study: str, pid: str, group: str, trials, episodes) -> tuple[str, str]:
    participant = store.create_participant(study, external_pid=pid, group=group)
    meta = {"protocol": "paper", "group": group, "passive_cues": CUES, "prior": 0.5}
    session = store.create_session("participant", "visit", meta=meta, participant_id=participant)
    for t in trials:
        assert store.add_passive_trial(session, t)
    for index, rows in episodes:
        sink = store.episode_sink(session, index)
        for row in rows:
            sink.write(row)
        sink.close()
    return participant, session


@pytest.fixture
def study(store, keyboard_logs):
    """A study with two participants (passive and active data) beside another study and an import."""
    study_id = store.create_study("pilot", {"id": "paper", "passive": {"training": 3}})
    a_trials = [
        trial(0, "training"),
        trial(1, "training"),
        trial(0, "test"),
        trial(1, "test", response=None, rt_ms=None, timed_out=True),
        trial(2, "test", response=None, rt_ms=None, interrupted=True),
    ]
    a = participant_session(
        store, study_id, PIDS["a"], "750ms", a_trials, [(0, keyboard_logs["none"]), (1, keyboard_logs["fog"])]
    )
    b = participant_session(
        store, study_id, PIDS["b"], "no-pressure", [trial(0, "test", "b")], [(0, keyboard_logs["money"])]
    )
    other = store.create_study("other")
    participant_session(store, other, "someone-else-entirely", "750ms", [trial(9, "test", "c")], [])
    return {"id": study_id, "a": a, "b": b, "a_trials": a_trials}


def read_csv(path: Path) -> tuple[list[str], list[list[str]]]:
    with open(path, encoding="utf-8", newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], rows[1:]


@pytest.fixture
def outside(tmp_path) -> Path:
    """A folder for the exports, apart from the database's files."""
    (tmp_path / "exports").mkdir()
    return tmp_path / "exports"


def test_the_export_writes_every_part_and_the_manifest_lists_each_file(store, study, outside):
    out = outside / "export"
    result = export_study(store, study["id"], out)
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    on_disk = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
    assert sorted(str(p.relative_to(out)) for p in result.paths) == on_disk
    listed = {f["path"]: f for f in manifest["files"]}
    assert sorted(listed) == [p for p in on_disk if p != "manifest.json"]
    for path, entry in listed.items():
        data = (out / path).read_bytes()
        assert (entry["bytes"], entry["sha256"]) == (len(data), hashlib.sha256(data).hexdigest()), path
    assert manifest["counts"] == {
        "participants": 2,
        "excluded_participants": 0,
        "deleted_participants": 0,
        "sessions": 2,
        "participant_sessions": 2,
        "pilot_participants_left_out": 0,
        "participant_events": 0,
        "passive_trials": 6,
        "episodes": 3,
        "steps": 180,
    }
    participant, session = study["a"]
    assert listed[f"episodes/{participant}_{session}_1_fog.jsonl"] | {"bytes": 0, "sha256": ""} == {
        "path": f"episodes/{participant}_{session}_1_fog.jsonl",
        "lines": 62,  # header, 60 steps, end
        "steps": 60,
        "bytes": 0,
        "sha256": "",
    }
    assert listed[f"passive/{participant}_{session}.jsonl"]["lines"] == 6
    assert listed["csv/steps.csv"]["rows"] == 180 and listed["csv/participants.csv"]["rows"] == 2
    assert manifest["study"]["protocol"] == {"id": "paper", "passive": {"training": 3}}
    assert manifest["empty"] is False and manifest["warnings"] == [] and result.warnings == ()
    assert len(result.episodes) == 3 and len(result.passive) == 2
    assert [e["condition"] for s in manifest["sessions"] for e in s["episodes"]] == ["none", "fog", "money"]
    assert [p.name for p in outside.iterdir()] == ["export"]  # no temporary folder left


def test_the_csv_tables_hold_the_study_sessions_and_participants_without_their_external_id(
    store, study, tmp_path
):
    export_study(store, study["id"], tmp_path / "x")
    directory = tmp_path / "x" / "csv"
    assert sorted(p.name for p in directory.iterdir()) == [
        "decisions.csv",
        "episodes.csv",
        "participant_events.csv",
        "participants.csv",
        "passive_trials.csv",
        "sessions.csv",
        "steps.csv",
    ]
    _, sessions = read_csv(directory / "sessions.csv")
    assert sorted(row[0] for row in sessions) == sorted([study["a"][1], study["b"][1]])
    header, participants = read_csv(directory / "participants.csv")
    assert tuple(header) == PARTICIPANT_COLUMNS + PARTICIPANT_SUMMARY_COLUMNS
    assert PARTICIPANT_COLUMNS[-1] == "interruptions"
    assert sorted((row[0], row[1]) for row in participants) == sorted(
        [(study["a"][0], "750ms"), (study["b"][0], "no-pressure")]
    )
    assert len(read_csv(directory / "passive_trials.csv")[1]) == 6
    assert len(read_csv(directory / "steps.csv")[1]) == 180


def test_each_hunt_s_row_names_its_participant_and_group_and_holds_the_metrics_of_its_log(
    store, study, tmp_path, keyboard_logs
):
    """What a first analysis needs without joining tables: episodes.csv has each hunt's participant, group,
    protocol trial and attempt and its metrics (those of `metrics_from_log`), the task-hunts files the same
    per participant; passive_trials.csv has each trial's participant and group."""
    repeat = [dict(keyboard_logs["fog"][0], study_trial={"step": 4, "trial": 1, "attempt": 1})]
    repeat += keyboard_logs["fog"][1:]
    sink = store.episode_sink(study["a"][1], 2)
    for row in repeat:
        sink.write(row)
    sink.close()
    export_study(store, study["id"], tmp_path / "x")
    header, rows = read_csv(tmp_path / "x" / "csv" / "episodes.csv")
    assert tuple(header) == EPISODE_COLUMNS + METRIC_COLUMNS + REALTIME_COLUMNS
    episodes = {
        (r["participant_id"], r["episode"]): r for r in (dict(zip(header, r, strict=True)) for r in rows)
    }
    a, b = study["a"][0], study["b"][0]
    expected = {(a, "0"): "none", (a, "1"): "fog", (a, "2"): "fog", (b, "0"): "money"}
    assert {key: r["condition"] for key, r in episodes.items()} == expected
    assert {key: r["group"] for key, r in episodes.items()} == {
        key: "750ms" if key[0] == a else "no-pressure" for key in expected
    }
    for (_, index), row in episodes.items():
        logged = repeat if index == "2" else keyboard_logs[row["condition"]]
        metrics = metrics_from_log(parse_rows(logged)).as_dict()
        for name in METRIC_COLUMNS:
            if name == "short_path":
                assert row[name] == ("true" if metrics["D_m"] < ETA_MIN_D_M else "false")
            else:
                value = metrics[name]
                assert row[name] == ("" if value is None else str(value)), name
    assert [episodes[(a, "2")][c] for c in ("study_step", "study_trial", "attempt")] == ["4", "1", "1"]
    assert [episodes[(a, "0")][c] for c in ("study_step", "study_trial", "attempt")] == ["", "", ""]
    assert float(episodes[(a, "0")]["D_m"]) > 0 and int(episodes[(a, "0")]["steps"]) == 60

    header, rows = read_csv(tmp_path / "x" / "csv" / "passive_trials.csv")
    assert tuple(header) == TRIAL_COLUMNS
    trials = [dict(zip(header, r, strict=True)) for r in rows]
    assert {(t["participant_id"], t["group"]) for t in trials} == {(a, "750ms"), (b, "no-pressure")}

    s = study["id"]
    name = f"study-{s}_subject-{a}_task-hunts_condition-fog_data.csv"
    header, rows = read_csv(tmp_path / "x" / "psychds" / "data" / name)
    hunts = [dict(zip(header, r, strict=True)) for r in rows]
    assert [h["episode"] for h in hunts] == ["1", "2"] and hunts[1]["attempt"] == "1"
    assert (
        hunts[0]["N_correct"] == episodes[(a, "1")]["correct"]
        and hunts[0]["D_m"] == episodes[(a, "1")]["D_m"]
    )


def test_each_participant_s_interruptions_are_counted_and_too_many_warned_about(
    store, keyboard_logs, tmp_path
):
    """A participant who reloaded: two passive trials left unanswered and a hunt cut before its end (its
    log ended `stopped`) are three interruptions; the protocol allows two before the export warns."""
    study_id = store.create_study("reloads", {"id": "mine", "max_interruptions": 2})
    cut = [trial(i, "test", interrupted=True, response=None, rt_ms=None) for i in range(2)]
    reloader, session = participant_session(store, study_id, PIDS["a"], "750ms", [*cut, trial(2, "test")], [])
    sink = store.episode_sink(session, 0)
    for row in keyboard_logs["fog"][:5]:  # the hunt was cut here: no end row
        sink.write(row)
    sink.close()
    assert store.end_open_episodes(session, "stopped", [0]) == [0]
    steady, _ = participant_session(store, study_id, PIDS["b"], "750ms", [trial(0, "test", "b")], [])
    exported = export_study(store, study_id, tmp_path / "x")
    _, rows = read_csv(tmp_path / "x" / "csv" / "participants.csv")
    column = PARTICIPANT_COLUMNS.index("interruptions")
    assert {row[0]: row[column] for row in rows} == {reloader: "3", steady: "0"}
    (warning,) = exported.warnings
    assert (
        warning.startswith(f"participant {reloader}: 3 interruptions") and "max_interruptions (2)" in warning
    )
    manifest = json.loads(exported.manifest.read_text(encoding="utf-8"))
    assert manifest["warnings"] == [warning]


def test_a_hunt_that_fell_behind_real_time_is_flagged_slowed_and_warned_about(store, keyboard_logs, tmp_path):
    """An overloaded server ran a participant's hunt slower than real time: its step rows' `lag_s` reach
    2.5 s, past the protocol's max_hunt_lag_s (2 s here); another hunt kept up (lag 0.03 s). The export
    says which in the hunts tables (`max_lag_s`, `slowed`), in episodes.csv and in the manifest."""
    study_id = store.create_study("overload", {"id": "mine", "max_hunt_lag_s": 2.0})
    _, slow = participant_session(store, study_id, PIDS["a"], "750ms", [trial(0, "test")], [])
    _, steady = participant_session(store, study_id, PIDS["b"], "750ms", [trial(0, "test", "b")], [])
    for session, lag in ((slow, 2.5), (steady, 0.03)):
        sink = store.episode_sink(session, 0)
        for row in keyboard_logs["none"]:
            sink.write(dict(row, lag_s=lag) if "pose" in row else row)
        sink.close()
    exported = export_study(store, study_id, tmp_path / "x")
    manifest = json.loads(exported.manifest.read_text(encoding="utf-8"))
    assert [(h["session"], h["max_lag_s"]) for h in manifest["slowed_hunts"]] == [(slow, 2.5)]
    (warning,) = [w for w in manifest["warnings"] if "slower than real time" in w]
    assert warning.startswith("1 hunt(s) ran slower than real time") and "max_hunt_lag_s (2 s)" in warning
    header, rows = read_csv(tmp_path / "x" / "csv" / "episodes.csv")
    lag = {r[header.index("session_id")]: r[header.index("max_lag_s")] for r in rows}
    assert lag == {slow: "2.5", steady: "0.03"}
    hunts = sorted((tmp_path / "x" / "psychds" / "data").glob("*task-hunts*"))
    flagged = {}
    for path in hunts:
        header, (row,) = read_csv(path)
        flagged[row[header.index("session_id")]] = (
            row[header.index("max_lag_s")],
            row[header.index("slowed")],
        )
    assert flagged == {slow: ("2.5", "true"), steady: ("0.03", "false")}


def test_the_psychds_dataset_follows_the_specification(store, study, tmp_path, keyboard_logs):
    export_study(store, study["id"], tmp_path / "x")
    root = tmp_path / "x" / "psychds"
    description = json.loads((root / "dataset_description.json").read_text(encoding="utf-8"))
    assert set(description) == DESCRIPTION_KEYS
    assert description["@context"] == "https://schema.org" and description["@type"] == "Dataset"
    assert description["name"] and description["description"]
    variables = description["variableMeasured"]
    assert all(
        v["@type"] == "PropertyValue"
        and v["name"]
        and v["description"]
        and set(v)
        <= {
            "@type",
            "name",
            "description",
            "unitText",
        }
        for v in variables
    )
    names = [v["name"] for v in variables]
    assert len(names) == len(set(names))

    files = sorted((root / "data").iterdir())
    a, b = study["a"][0], study["b"][0]
    s = study["id"]
    assert [f.name for f in files] == sorted(
        [
            f"study-{s}_subject-{a}_task-passive_condition-750ms_data.csv",
            f"study-{s}_subject-{a}_task-active_condition-none_data.csv",
            f"study-{s}_subject-{a}_task-active_condition-fog_data.csv",
            f"study-{s}_subject-{b}_task-passive_condition-nopressure_data.csv",
            f"study-{s}_subject-{b}_task-active_condition-money_data.csv",
            f"study-{s}_subject-{a}_task-hunts_condition-none_data.csv",
            f"study-{s}_subject-{a}_task-hunts_condition-fog_data.csv",
            f"study-{s}_subject-{b}_task-hunts_condition-money_data.csv",
        ]
    )
    columns: set[str] = set()
    for f in files:
        assert FILE_REGEX.fullmatch(f.name), f.name
        keys = [part.split("-", 1)[0] for part in f.name.removesuffix("_data.csv").split("_")]
        assert keys == ["study", "subject", "task", "condition"]
        header, rows = read_csv(f)
        assert len(header) == len(set(header)) and all(len(row) == len(header) for row in rows)
        task = f.name.split("task-")[1].split("_")[0]
        assert (
            tuple(header)
            == {"passive": PASSIVE_COLUMNS, "active": ACTIVE_COLUMNS, "hunts": HUNT_COLUMNS}[task]
        )
        columns.update(header)
        if "task-active" in f.name:
            condition = f.name.split("condition-")[1].removesuffix("_data.csv")
            steps = [r for r in keyboard_logs[condition] if r["type"] == "step"]
            assert len(rows) == len(steps)
            row = dict(zip(header, rows[-1], strict=True))
            assert (row["condition"], row["k"], float(row["x_m"])) == (
                condition,
                str(steps[-1]["k"]),
                steps[-1]["pose"][0],
            )
            outcomes = [
                dict(zip(header, r, strict=True)) for r in rows if r[header.index("outcome_accepted")]
            ]
            decided = [r for r in steps if r["outcome"] is not None]
            assert len(outcomes) == len(decided) > 0
            assert outcomes[0]["outcome_info_bits"] == str(decided[0]["outcome"]["info_bits"])
    assert set(names) == columns  # every column is listed, and nothing else

    header, rows = read_csv(root / "data" / f"study-{s}_subject-{a}_task-passive_condition-750ms_data.csv")
    trials = [dict(zip(header, row, strict=True)) for row in rows]
    assert [t["trial_id"] for t in trials] == [t.id for t in study["a_trials"]]
    assert trials[0]["cue_names"] == "colour shape" and trials[0]["left_cues"] == "1 0"
    missed = trials[3]
    assert (missed["response"], missed["timed_out"], missed["correct"], missed["deadline_ms"]) == (
        "",
        "true",
        "",
        "750.0",
    )
    assert trials[4]["interrupted"] == "true" and trials[0]["correct"] == "false"


def test_each_passive_log_reads_back_as_stored(store, study, tmp_path):
    result = export_study(store, study["id"], tmp_path / "x")
    participant, session = study["a"]
    [path] = [p for p in result.passive if p.name == f"{participant}_{session}.jsonl"]
    log = read_passive_log(path)
    assert log.trials == tuple(store.passive_trials(session))
    assert log.trials == tuple(study["a_trials"])
    assert (log.header["participant"], log.header["session"], log.header["study"], log.header["group"]) == (
        participant,
        session,
        study["id"],
        "750ms",
    )
    assert log.header["cues"] == CUES and log.header["prior"] == 0.5


def test_each_episode_log_is_the_stored_log_and_reads_like_a_robot_log(store, study, tmp_path, keyboard_logs):
    result = export_study(store, study["id"], tmp_path / "x")
    participant, session = study["a"]
    names = sorted(p.name for p in result.episodes if p.name.startswith(participant))
    assert names == [f"{participant}_{session}_0_none.jsonl", f"{participant}_{session}_1_fog.jsonl"]
    first, second = (tmp_path / "x" / "episodes" / name for name in names)
    assert read_log(first).rows == keyboard_logs["none"]
    assert read_log(second).rows == keyboard_logs["fog"]
    assert read_log(second).header["agent"]["name"] == "keyboard"
    assert [e.log.rows for e in read_jsonl(second).episodes] == [keyboard_logs["fog"]]  # as `fit` reads it
    assert metrics_from_log(read_log(second)).steps == 60
    stored = io.StringIO(newline="")
    store.export_jsonl(session, stored)
    assert (first.read_bytes() + second.read_bytes()).decode("utf-8") == stored.getvalue()


def test_no_exported_byte_holds_an_external_pid(store, study, tmp_path):
    result = export_study(store, study["id"], tmp_path / "x")
    for path in result.paths:
        data = path.read_bytes()
        for pid in [*PIDS.values(), "someone-else-entirely"]:
            assert pid.encode() not in data, path


def test_an_external_pid_stored_elsewhere_fails_the_export_and_leaves_nothing(store, study, outside):
    participant, _ = study["b"]
    store.create_session("participant", f"visit of {PIDS['b']}", participant_id=participant)
    with pytest.raises(ValueError, match=r"external pid .* csv/sessions.csv"):
        export_study(store, study["id"], outside / "x")
    assert list(outside.iterdir()) == []


def test_an_unknown_study_or_a_used_folder_is_refused_before_anything_is_written(store, study, outside):
    with pytest.raises(UnknownStudy, match="unknown study 'nope'"):
        export_study(store, "nope", outside / "x")
    assert list(outside.iterdir()) == []
    (outside / "used").mkdir()
    (outside / "used" / "keep.txt").write_text("mine", encoding="utf-8")
    with pytest.raises(ValueError, match="not an empty folder"):
        export_study(store, study["id"], outside / "used")
    assert [p.name for p in (outside / "used").iterdir()] == ["keep.txt"]
    (outside / "empty").mkdir()
    assert export_study(store, study["id"], outside / "empty").counts["episodes"] == 3


def test_a_study_without_sessions_exports_empty_tables_and_says_so(store, tmp_path):
    study_id = store.create_study("nobody yet")
    store.create_participant(study_id, external_pid="not-consented-yet-1234")
    result = export_study(store, study_id, tmp_path / "x")
    manifest = json.loads(result.manifest.read_text(encoding="utf-8"))
    assert manifest["empty"] is True and "no sessions" in manifest["notes"][0]
    assert manifest["counts"]["sessions"] == 0 and manifest["counts"]["participants"] == 1
    for path in result.csv:
        header, rows = read_csv(path)
        assert header and (rows == [] or path.name == "participants.csv")
    assert list((tmp_path / "x" / "psychds" / "data").iterdir()) == []
    description = json.loads(result.psychds[0].read_text(encoding="utf-8"))
    assert description["variableMeasured"] == []
    assert result.episodes == () and result.passive == ()


def test_a_session_without_its_cue_table_keeps_its_trials_and_warns(store, tmp_path):
    study_id = store.create_study("s")
    participant = store.create_participant(study_id, group="500ms")
    session = store.create_session("participant", "v", meta={"group": "500ms"}, participant_id=participant)
    store.add_passive_trial(session, trial(0, "test"))
    result = export_study(store, study_id, tmp_path / "x")
    assert result.passive == () and len(result.warnings) == 1
    assert session in result.warnings[0] and "passive_cues" in result.warnings[0]
    [data] = (tmp_path / "x" / "psychds" / "data").iterdir()
    assert data.name.endswith("_task-passive_condition-500ms_data.csv") and len(read_csv(data)[1]) == 1


def test_keyword_labels_are_letters_and_digits_and_never_shared():
    labels = KeywordLabels(missing="nogroup")
    assert [labels(v) for v in ("750ms", "no pressure!", None, "é")] == [
        "750ms",
        "nopressure",
        "nogroup",
        "x",
    ]
    clash = labels("no-pressure")
    assert clash.startswith("nopressure") and clash != "nopressure" and clash.isalnum()
    assert labels("no pressure!") == "nopressure" and labels("no-pressure") == clash


def assert_usage_error(proc, fragment: str) -> None:
    err = proc.stderr.decode()
    assert proc.returncode == 2 and err.count("\n") == 1 and fragment in err, err


def test_the_cli_exports_a_study_and_keeps_session_export_apart(db_url, tmp_path):
    with Store(db_url) as store:
        study_id = store.create_study("cli")
        participant = store.create_participant(study_id, group="g1")
        session = store.create_session("participant", "v", participant_id=participant)
        store.add_passive_trial(session, trial(0, "test"))
    out = tmp_path / "study"
    proc = cli("export", "--study", study_id, "--out", str(out), "--database-url", db_url)
    assert proc.returncode == 0, proc.stderr.decode()
    assert str(out) in proc.stdout.decode() and (out / "manifest.json").is_file()
    # the session's trial has no cue table: a warning, on stderr
    assert "warning" in proc.stderr.decode() and session in proc.stderr.decode()
    assert_one_line_error(
        cli("export", "--study", "nope", "--out", str(tmp_path / "n"), "--database-url", db_url),
        "unknown study 'nope'",
    )
    assert_usage_error(
        cli("export", session, "--study", study_id, "--out", str(tmp_path / "n"), "--database-url", db_url),
        "argument --study: not allowed with argument SESSION",
    )
    assert_one_line_error(
        cli("export", "--study", study_id, "--out", "-", "--database-url", db_url), "--out DIR"
    )
    assert_one_line_error(
        cli("export", "--study", study_id, "--out", str(tmp_path / "n"), "--csv", str(tmp_path / "c")),
        "--csv",
    )
    assert_usage_error(cli("export", "--out", str(tmp_path / "n")), "one of the arguments SESSION --study")
    assert not (tmp_path / "n").exists()


def test_an_episode_stored_while_the_export_runs_gets_its_file_under_its_own_index(
    store, study, outside, keyboard_logs, monkeypatch
):
    _, session = study["b"]
    export_csv = study_export.export_csv

    def then_an_episode_begins(store_, directory, session_ids):
        paths = export_csv(store_, directory, session_ids)
        sink = store.episode_sink(session, 5)  # indices need not be consecutive
        for row in keyboard_logs["fog"]:
            sink.write(row)
        sink.close()
        return paths

    monkeypatch.setattr(study_export, "export_csv", then_an_episode_begins)
    result = export_study(store, study["id"], outside / "x")
    [late] = [p for p in result.episodes if p.name.endswith(f"{session}_5_fog.jsonl")]
    assert read_log(late).rows == keyboard_logs["fog"]
    assert result.counts["episodes"] == 4


def test_pilot_participants_are_left_out_unless_asked_for_and_their_recruitment_ids_never_leave(
    db_url, tmp_path, keyboard_logs
):
    recruitment = {"PROLIFIC_PID": "PILOT-PROLIFIC-0123", "SESSION_ID": "pilot-session-4567"}
    with Store(db_url) as store:
        study_id = store.create_study("with a pilot")
        real = store.create_participant(study_id, group="g1")
        pilot = store.create_participant(study_id, group="g1", pilot=True, recruitment=recruitment)
        for who in (real, pilot):
            session = store.create_session(
                "participant", "v", meta={"passive_cues": CUES, "prior": 0.5}, participant_id=who
            )
            store.add_passive_trial(session, trial(0, "test", tag=who[:6]))
        store.add_participant_event(pilot, "fullscreen", {"state": "exit"}, step=3)
    out = tmp_path / "default"
    proc = cli("export", "--study", study_id, "--out", str(out), "--database-url", db_url)
    assert proc.returncode == 0, proc.stderr.decode()
    manifest = json.loads((out / "manifest.json").read_text(encoding="utf-8"))
    assert manifest["counts"]["pilot_participants_left_out"] == 1 and manifest["counts"]["participants"] == 1
    assert [r[0] for r in read_csv(out / "csv" / "participants.csv")[1]] == [real]
    assert read_csv(out / "csv" / "participant_events.csv")[1] == []
    assert not any(pilot in p.name for p in (out / "psychds" / "data").iterdir())
    out = tmp_path / "with-pilot"
    proc = cli("export", "--study", study_id, "--out", str(out), "--include-pilot", "--database-url", db_url)
    assert proc.returncode == 0, proc.stderr.decode()
    header, rows = read_csv(out / "csv" / "participants.csv")
    assert [(r[0], r[header.index("pilot")], r[header.index("fullscreen_exits")]) for r in rows] == [
        (real, "false", "0"),
        (pilot, "true", "1"),
    ]
    everything = b"".join(p.read_bytes() for p in out.rglob("*") if p.is_file())
    assert all(v.encode() not in everything for v in recruitment.values())
    assert_one_line_error(
        cli("export", "S", "--out", str(tmp_path / "x.jsonl"), "--include-pilot", "--database-url", db_url),
        "--include-pilot goes with --study",
    )
