"""`export_csv(store, out_dir, session_ids)`: the store's tables as CSV files for analysis, one file per
table, its header row always written.

| file | one row per | columns |
|---|---|---|
| sessions.csv | session | `SESSION_COLUMNS` (`meta` as JSON) |
| episodes.csv | episode | `EPISODE_COLUMNS` (`episode` is the index within the session) |
| steps.csv | step row | `STEP_COLUMNS`, flattened from the row's JSON |
| decisions.csv | observe/classify decision | `DECISION_COLUMNS` |
| passive_trials.csv | passive trial | `TRIAL_COLUMNS` |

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
from sim.passive_log import TRIAL_FIELDS

SESSION_COLUMNS = ("id", "kind", "label", "created_at", "finished_at", "study_id", "participant_id", "meta")
EPISODE_COLUMNS = (
    "session_id",
    "episode",
    "scenario_id",
    "condition",
    "seed",
    "agent_name",
    "steps",
    "end_reason",
    "created_at",
)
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
TRIAL_COLUMNS = ("id", "session_id", *TRIAL_FIELDS[1:], "issued_at", "received_at", "created_at")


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
    row = json.loads(text)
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
                EPISODE_COLUMNS,
                ([e.session_id, e.index, *attrs(e, EPISODE_COLUMNS[2:])] for e in rows.episodes()),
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
                (attrs(t, TRIAL_COLUMNS) for t in rows.passive_trials()),
            ),
        ]
