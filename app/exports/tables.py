"""`export_csv(store, out_dir, session_ids)`: the store's tables as CSV files for analysis, one file per
table, its header row always written.

| file | one row per | columns |
|---|---|---|
| sessions.csv | session | `SESSION_COLUMNS` (`meta` as JSON) |
| episodes.csv | episode | `EPISODE_COLUMNS` (`episode`: the index in its session), `METRIC_COLUMNS`, |
| | | `REALTIME_COLUMNS` (`max_lag_s`) |
| steps.csv | step row | `STEP_COLUMNS`, flattened from the row's JSON |
| decisions.csv | observe/classify decision | `DECISION_COLUMNS` |
| passive_trials.csv | passive trial | `TRIAL_COLUMNS` |

episodes.csv names each hunt's participant and group (empty for a robot's session) and, for a study's hunt,
its protocol step, trial and `attempt` (0 for the first; a repeat after a cut hunt is 1, ...; empty for
hunts logged before the header said so); `METRIC_COLUMNS` are `sim.metrics.Metrics` computed from the
episode's log as stored, and `short_path` marks a path shorter than `sim.metrics.ETA_MIN_D_M`, whose η's
say little. passive_trials.csv names the participant and group of each trial's session.

Lists (`visible`, `active`, the cues) are space-separated; booleans are `true`/`false`; None is empty;
times are ISO 8601 in UTC. Rows come in session order (oldest first), then episode index, then k.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterable, Sequence
from datetime import datetime
from pathlib import Path
from typing import Any

from app.store import Store
from app.store.table_rows import TableRows
from sim.metrics import ETA_MIN_D_M, Metrics, MetricsAccumulator
from sim.passive_log import TRIAL_FIELDS

SESSION_COLUMNS = ("id", "kind", "label", "created_at", "finished_at", "study_id", "participant_id", "meta")
EPISODE_COLUMNS = (
    "session_id",
    "episode",
    "participant_id",
    "group",
    "scenario_id",
    "condition",
    "seed",
    "agent_name",
    "study_step",
    "study_trial",
    "attempt",
    "steps",
    "end_reason",
    "created_at",
)
# the episode's metrics (sim.metrics.Metrics, without the steps and end reason listed above)
METRIC_COLUMNS = (
    "n_targets",
    "D_m",
    "N_v",
    "correct",
    "features_correct",
    "B_bits",
    "J",
    "eta_P",
    "eta_B",
    "eta_J",
    "eta_v",
    "short_path",
    "time_s",
    "collisions",
    "contact_s",
    "refused",
)
# a participant's hunt: the largest lag behind real time of its steps (their `lag_s`; empty for a robot's)
REALTIME_COLUMNS = ("max_lag_s",)


def with_lag(largest: float | None, row: dict[str, Any]) -> float | None:
    """The largest step lag so far (None: none seen yet), with this step row's `lag_s` if it has one."""
    lag = row.get("lag_s")
    if isinstance(lag, (int, float)) and not isinstance(lag, bool):
        return max(largest or 0.0, float(lag))
    return largest


STEP_COLUMNS = (
    "session_id",
    "episode",
    "k",
    "t_s",
    "x_m",
    "y_m",
    "theta_rad",
    "odom_x_m",
    "odom_y_m",
    "odom_theta_rad",
    "v_mps",
    "w_radps",
    "v_applied_mps",
    "w_applied_radps",
    "clipped",
    "test_kind",
    "test_target",
    "test_feature",
    "test_label",
    "mode",
    "J",
    "B",
    "visible",
    "active",
    "contact",
)
DECISION_COLUMNS = (
    "session_id",
    "episode",
    "k",
    "kind",
    "target",
    "accepted",
    "code",
    "feature",
    "value",
    "label",
    "correct",
    "info_bits",
)
# the passive log's fields, and the server's clock
TRIAL_COLUMNS = (
    "id",
    "session_id",
    "participant_id",
    "group",
    *TRIAL_FIELDS[1:],
    "issued_at",
    "received_at",
    "created_at",
)


def cell(value: Any) -> Any:
    """A value as the CSV files write it (the module docstring)."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, datetime):
        return value.isoformat()
    if isinstance(value, list | tuple):
        return " ".join(str(cell(v)) for v in value)
    return value


def _pose(value: Any) -> list[Any]:
    return list(value)[:3] if isinstance(value, list) and len(value) >= 3 else [None, None, None]


def step_cells(session_id: str, episode: int, text: str) -> list[Any]:
    """A step row's `STEP_COLUMNS`, from its stored text."""
    return row_cells(session_id, episode, json.loads(text))


def row_cells(session_id: str, episode: int, row: dict[str, Any]) -> list[Any]:
    """A step row's `STEP_COLUMNS`, from the row."""
    action = row.get("action") or {}
    test = row.get("test") or {}
    return [
        session_id,
        episode,
        row.get("k"),
        row.get("t_s"),
        *_pose(row.get("pose")),
        *_pose(row.get("odometry")),
        action.get("v_mps"),
        action.get("w_radps"),
        action.get("v_applied_mps"),
        action.get("w_applied_radps"),
        action.get("clipped"),
        test.get("kind"),
        test.get("target"),
        test.get("feature"),
        test.get("label"),
        row.get("mode"),
        row.get("J"),
        row.get("B"),
        row.get("visible"),
        row.get("active"),
        row.get("contact"),
    ]


def metric_cells(metrics: Metrics) -> list[Any]:
    """An episode's `METRIC_COLUMNS`."""
    values = metrics.as_dict()
    values["short_path"] = metrics.D_m < ETA_MIN_D_M
    return [values[c] for c in METRIC_COLUMNS]


def study_trial_cells(header: dict[str, Any]) -> list[Any]:
    """A hunt's protocol step, trial and attempt (its header's `study_trial`; None each when absent)."""
    trial = header.get("study_trial")
    if not isinstance(trial, dict):
        return [None, None, None]
    return [trial.get("step"), trial.get("trial"), trial.get("attempt")]


def _episode_rows(rows: TableRows, people: dict[str, tuple[str | None, str | None]]) -> list[list[Any]]:
    """episodes.csv's rows: each episode's columns and the metrics of its log, fed one stored step at a time
    (one pass over the steps for all episodes; only the accumulators are kept)."""
    head: dict[tuple[str, int], list[Any]] = {}
    acc: dict[tuple[str, int], tuple[MetricsAccumulator, str | None]] = {}
    lags: dict[tuple[str, int], float | None] = {}
    for e in rows.episodes():
        header = json.loads(e.header_row)
        participant_id, group = people.get(e.session_id, (None, None))
        key = (e.session_id, e.index)
        head[key] = [
            e.session_id,
            e.index,
            participant_id,
            group,
            e.scenario_id,
            e.condition,
            e.seed,
            e.agent_name,
            *study_trial_cells(header),
            e.steps,
            e.end_reason,
            e.created_at,
        ]
        acc[key] = (MetricsAccumulator(header), e.end_reason)
    for session_id, index, text in rows.steps():
        entry = acc.get((session_id, index))
        if entry is not None:  # an episode begun after the episodes were read has no row yet
            row = json.loads(text)
            entry[0].add(row)
            lags[(session_id, index)] = with_lag(lags.get((session_id, index)), row)
    return [[*head[key], *metric_cells(a.metrics(reason)), lags.get(key)] for key, (a, reason) in acc.items()]


def _write(path: Path, columns: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    with open(path, "w", encoding="utf-8", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(columns)
        for row in rows:
            writer.writerow([cell(v) for v in row])
    return path


def export_csv(store: Store, out_dir: str | Path, session_ids: Sequence[str] | None = None) -> list[Path]:
    """One CSV per table (sessions, episodes, steps, decisions, passive_trials) in `out_dir`, for the
    given sessions (default: all); returns their paths. Each file has its header row. An unknown session
    raises `UnknownSession` before any file is written."""
    directory = Path(out_dir)
    directory.mkdir(parents=True, exist_ok=True)

    def attrs(obj: Any, names: Sequence[str]) -> list[Any]:
        return [getattr(obj, name) for name in names]

    with store.tables(session_ids) as rows:
        people = rows.session_people()
        return [
            _write(
                directory / "sessions.csv",
                SESSION_COLUMNS,
                (
                    [*attrs(r, SESSION_COLUMNS[:-1]), json.dumps(r.meta, separators=(",", ":"))]
                    for r in rows.sessions()
                ),
            ),
            _write(
                directory / "episodes.csv",
                EPISODE_COLUMNS + METRIC_COLUMNS + REALTIME_COLUMNS,
                _episode_rows(rows, people),
            ),
            _write(
                directory / "steps.csv",
                STEP_COLUMNS,
                (step_cells(session_id, index, text) for session_id, index, text in rows.steps()),
            ),
            _write(
                directory / "decisions.csv",
                DECISION_COLUMNS,
                (
                    [session_id, index, *attrs(d, DECISION_COLUMNS[2:])]
                    for session_id, index, d in rows.decisions()
                ),
            ),
            _write(
                directory / "passive_trials.csv",
                TRIAL_COLUMNS,
                (
                    [
                        t.id,
                        t.session_id,
                        *people.get(t.session_id, (None, None)),
                        *attrs(t, TRIAL_COLUMNS[4:]),
                    ]
                    for t in rows.passive_trials()
                ),
            ),
        ]
