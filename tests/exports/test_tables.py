"""CSV export (app/exports/tables.py): one file per table, each with its header row and one row per stored
record."""

from __future__ import annotations

import csv

from app.exports.tables import (
    DECISION_COLUMNS,
    EPISODE_COLUMNS,
    METRIC_COLUMNS,
    REALTIME_COLUMNS,
    SESSION_COLUMNS,
    STEP_COLUMNS,
    TRIAL_COLUMNS,
    export_csv,
)
from app.store import PassiveTrialRecord
from sim.metrics import metrics_from_log

FILES = ("sessions.csv", "episodes.csv", "steps.csv", "decisions.csv", "passive_trials.csv")


def read(path) -> tuple[list[str], list[dict[str, str]]]:
    with open(path, encoding="utf-8", newline="") as f:
        rows = list(csv.reader(f))
    return rows[0], [dict(zip(rows[0], row, strict=True)) for row in rows[1:]]


def test_every_table_is_written_with_its_header_and_its_rows(store, two_episode_file, tmp_path):
    [imported] = store.import_jsonl(two_episode_file)
    participant = store.create_session("participant", "p1")
    for i in range(3):
        store.add_passive_trial(
            participant,
            PassiveTrialRecord(
                f"t{i}", "main", 0, i, [1, 0], [0, 1], "left", "left", 400.0, None, False, True
            ),
        )
    paths = export_csv(store, tmp_path / "csv")
    assert [p.name for p in paths] == list(FILES)
    logs = store.episode_logs(imported)
    n_steps = sum(len(log.steps) for log in logs)
    n_decisions = sum(row["outcome"] is not None for log in logs for row in log.steps)
    assert n_decisions > 0
    expected = {
        "sessions.csv": (SESSION_COLUMNS, 2),
        "episodes.csv": (EPISODE_COLUMNS + METRIC_COLUMNS + REALTIME_COLUMNS, 2),
        "steps.csv": (STEP_COLUMNS, n_steps),
        "decisions.csv": (DECISION_COLUMNS, n_decisions),
        "passive_trials.csv": (TRIAL_COLUMNS, 3),
    }
    for path in paths:
        header, rows = read(path)
        columns, count = expected[path.name]
        assert (tuple(header), len(rows)) == (columns, count), path.name

    _, steps = read(tmp_path / "csv" / "steps.csv")
    first = logs[0].steps[0]
    assert steps[0]["session_id"] == imported and steps[0]["episode"] == "0" and steps[0]["k"] == "0"
    assert float(steps[0]["x_m"]) == first["pose"][0] and float(steps[0]["t_s"]) == first["t_s"]
    assert steps[0]["contact"] in ("true", "false")
    assert [row["episode"] for row in steps].count("1") == 120
    seen = next(row for row in steps if row["visible"])
    assert all(name for name in seen["visible"].split(" "))
    _, trials = read(tmp_path / "csv" / "passive_trials.csv")
    assert (trials[0]["left_cues"], trials[0]["deadline_ms"], trials[0]["feedback"]) == ("1 0", "", "true")
    assert (trials[0]["participant_id"], trials[0]["group"]) == ("", "")  # a session of nobody's
    _, episodes = read(tmp_path / "csv" / "episodes.csv")
    for row, log in zip(
        episodes, logs, strict=True
    ):  # the metrics of each episode's log, as sim computes them
        m = metrics_from_log(log)
        assert (int(row["N_v"]), int(row["J"]), float(row["D_m"]), row["participant_id"]) == (
            m.N_v,
            m.J,
            m.D_m,
            "",
        )


def test_the_export_can_be_limited_to_sessions_and_an_empty_store_gives_headers_only(
    store, episode_file, tmp_path
):
    assert all(len(read(p)[1]) == 0 for p in export_csv(store, tmp_path / "empty"))
    [one] = store.import_jsonl(episode_file)
    store.import_jsonl(episode_file, allow_duplicate=True)  # a second session of the same bytes
    paths = export_csv(store, tmp_path / "one", [one])
    counts = {p.name: len(read(p)[1]) for p in paths}
    assert counts["sessions.csv"] == 1 and counts["episodes.csv"] == 1 and counts["steps.csv"] == 300
