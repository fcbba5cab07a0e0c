"""The study export's Psych-DS dataset (`psychds/`, app.exports.study): the data files' columns, their
descriptions, the keyword labels in file names, the data files written row by row, and
`dataset_description.json` with its README.

One data file per participant and task, `study-X_subject-Y_task-Z_condition-W_data.csv` (`data_file_name`):
`task-passive` (condition: the group) holds the passive trials (`PASSIVE_COLUMNS`), `task-active`
(condition: the episode's condition) the step rows with the outcome of the test made in each
(`ACTIVE_COLUMNS`), `task-hunts` (condition: the episode's condition) one row per hunt with its metrics
(`HUNT_COLUMNS`). `dataset_description.json` lists every column of every data file in
`variableMeasured`, as PropertyValue objects (`VARIABLES`: a description, and a unit where there is one).

Keyword values are letters and digits only (`KeywordLabels`): every other character is dropped, a value
left empty becomes "x", a session without a group "nogroup"; a value whose label another value took first
(in export order) gets the first 8 hex digits of its SHA-256 appended. The export's manifest maps each
label back to its value.
"""

from __future__ import annotations

import csv
import hashlib
import json
import re
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from app.exports.tables import METRIC_COLUMNS, STEP_COLUMNS, cell
from app.store.models import utcnow
from app.store.records import PassiveTrialRecord, SessionSummary, Study

PSYCHDS_SCHEMA_VERSION = "Psych-DS 1.0.0"  # the rules the dataset follows (tests/exports/test_psychds.py)
OUTCOME_COLUMNS = (
    "outcome_accepted",
    "outcome_code",
    "outcome_feature",
    "outcome_value",
    "outcome_label",
    "outcome_correct",
    "outcome_info_bits",
)
PASSIVE_COLUMNS = (
    "subject_id",
    "group",
    "session_id",
    "trial_id",
    "phase",
    "block",
    "trial",
    "cue_names",
    "left_cues",
    "right_cues",
    "correct_side",
    "response",
    "correct",
    "rt_ms",
    "deadline_ms",
    "timed_out",
    "feedback",
    "interrupted",
    "server_ms",
    "late",
    "rt_flag",
    "client_response",
    "draw",
)
ACTIVE_COLUMNS = (
    "subject_id",
    *STEP_COLUMNS[:2],  # session_id, episode
    "scenario_id",
    "condition",
    *STEP_COLUMNS[2:],
    *OUTCOME_COLUMNS,
)
# one row per hunt: what it was and its metrics (`correct` is `N_correct`: in task-passive it is a trial's)
HUNT_COLUMNS = (
    "subject_id",
    "group",
    *STEP_COLUMNS[:2],  # session_id, episode
    "scenario_id",
    "condition",
    "seed",
    "study_step",
    "study_trial",
    "attempt",
    "end_reason",
    "steps",
    *(("N_correct" if c == "correct" else c) for c in METRIC_COLUMNS),
    "max_lag_s",
    "slowed",
)
# Psych-DS asks for every column in variableMeasured; a description (and a unit) makes each one readable.
VARIABLES: dict[str, tuple[str, str | None]] = {
    "subject_id": ("the participant's opaque id in the store (32 hex digits)", None),
    "group": ("the participant's group (the passive deadline condition) for this session", None),
    "session_id": ("the store's id of the participant's visit (32 hex digits)", None),
    "trial_id": ("the passive trial's unique id, made by the browser", None),
    "phase": ("passive task phase: training (with feedback) or test", None),
    "block": ("block number of the trial", None),
    "trial": ("trial number within its block", None),
    "cue_names": ("the cue names, space-separated, in the order of left_cues and right_cues", None),
    "left_cues": ("the left stimulus's cues, 0/1 space-separated; 1 is the cue's second value", None),
    "right_cues": ("the right stimulus's cues, 0/1 space-separated; 1 is the cue's second value", None),
    "correct_side": ("the side holding the treasure: left or right", None),
    "response": ("the side picked: left, right, or empty when the deadline ended the trial", None),
    "correct": ("whether the response picked the treasure; empty without a response", None),
    "rt_ms": ("response time from stimulus onset", "ms"),
    "deadline_ms": ("the trial's response deadline; empty for none", "ms"),
    "timed_out": ("true when the deadline ended the trial without a response", None),
    "feedback": ("whether win/lose feedback was shown after the trial", None),
    "interrupted": ("true when the participant left the trial (a reload) before answering", None),
    "server_ms": ("the server's interval from issuing the trial to receiving its answer", "ms"),
    "late": (
        "true when the page said it answered in time but the server received the answer later than the "
        "deadline plus the protocol's network_allowance_ms: then stored as timed out",
        None,
    ),
    "rt_flag": (
        "why rt_ms does not fit server_ms: rt_above_server_interval, rt_below_server_interval (by more "
        "than the network allowance), or empty",
        None,
    ),
    "client_response": ("the side the page sent for a late answer (response is then empty)", None),
    "draw": ("the 128-bit key (hex) the trial's stimuli were drawn from: the manifest's hidden_draws", None),
    "episode": ("the active episode's index within its session (0-based)", None),
    "scenario_id": ("the scenario (world) of the episode", None),
    "condition": ("the episode's condition: none, money or fog", None),
    "k": ("step index within the episode; the step runs from t_k to t_k+1", None),
    "t_s": ("time at the end of the step", "s"),
    "x_m": ("true x position after the step", "m"),
    "y_m": ("true y position after the step", "m"),
    "theta_rad": ("true heading after the step", "rad"),
    "odom_x_m": ("odometry x estimate after the step (empty when the pose is known)", "m"),
    "odom_y_m": ("odometry y estimate after the step (empty when the pose is known)", "m"),
    "odom_theta_rad": ("odometry heading estimate after the step (empty when the pose is known)", "rad"),
    "v_mps": ("forward speed asked for", "m/s"),
    "w_radps": ("turn rate asked for", "rad/s"),
    "v_applied_mps": ("forward speed applied after clipping", "m/s"),
    "w_applied_radps": ("turn rate applied after clipping", "rad/s"),
    "clipped": ("whether the command was clipped to the body's limits", None),
    "test_kind": ("the test asked for at this step: observe, classify, or empty", None),
    "test_target": ("the target the test was about", None),
    "test_feature": ("the feature asked for (empty: the next one in order)", None),
    "test_label": ("the class label given by a classify test", None),
    "mode": ("the active sub-policy (for a participant: the input mode)", None),
    "J": ("features observed so far (in task-hunts: in the whole hunt)", None),
    "B": ("information gathered so far", "bit"),
    "visible": ("target ids in view after the step, space-separated", None),
    "active": ("target ids in the interaction region after the step, space-separated", None),
    "contact": ("whether the body touched a wall or obstacle during the step", None),
    "outcome_accepted": ("whether the test was accepted (refusals have a code)", None),
    "outcome_code": ("why the test was refused; empty when accepted", None),
    "outcome_feature": ("the feature an observe test revealed", None),
    "outcome_value": ("the value that was revealed", None),
    "outcome_label": ("the class label a classify test gave", None),
    "outcome_correct": ("whether the classification was correct", None),
    "outcome_info_bits": ("information the revealed feature gave about the class", "bit"),
    # task-hunts: one row per hunt (sim.metrics; the README's metrics table)
    "seed": (
        "the hunt's seed (its 128-bit draw key as a decimal integer): the manifest's hidden_draws",
        None,
    ),
    "study_step": (
        "the protocol step (0-based) the hunt belongs to; empty for hunts logged without it",
        None,
    ),
    "study_trial": ("the hunt's trial within its protocol step (0-based)", None),
    "attempt": ("0 for a trial's first hunt; 1, 2, ... for its repeats after a cut hunt", None),
    "end_reason": (
        "why the hunt ended: all_classified, time_up, stopped (cut before its end), crashed (a server crash)",
        None,
    ),
    "steps": ("steps in the hunt's log", None),
    "n_targets": ("targets in the world", None),
    "D_m": ("path length from the start pose (true poses)", "m"),
    "N_v": ("targets classified", None),
    "N_correct": ("classifications that match the hidden class", None),
    "features_correct": ("features read as their true value (differs from J under recognition noise)", None),
    "B_bits": ("information gathered in the hunt: the sum over revealed features of I(Y_i; X_i, S)", "bit"),
    "eta_P": ("path efficiency 1/D; empty when D is 0", "1/m"),
    "eta_B": ("information per metre B/D; empty when D is 0", "bit/m"),
    "eta_J": ("information per feature read B/J; empty when J is 0", "bit"),
    "eta_v": ("targets classified per metre N_v/D; empty when D is 0", "1/m"),
    "short_path": ("true when D is below 2 m: the hunt's eta figures say little", None),
    "time_s": ("time the hunt ran", "s"),
    "collisions": ("onsets of contact with a wall or obstacle", None),
    "contact_s": ("time in contact with a wall or obstacle", "s"),
    "refused": ("tests the simulator refused (out of reach, already read, over budget, ...)", None),
    "max_lag_s": (
        "the hunt's largest lag behind real time: how long after its due time its latest step ran (an "
        "overloaded server runs a hunt slower than real time); empty for a log without step lags",
        "s",
    ),
    "slowed": (
        "true when max_lag_s is above the protocol's max_hunt_lag_s: the hunt ran slower than real time",
        None,
    ),
}
_NOT_KEYWORD = re.compile(r"[^A-Za-z0-9]+")
_PLAIN = (float, int, str)


class KeywordLabels:
    """Psych-DS keyword labels (letters and digits) for one keyword's values, given in export order: see
    the module's docstring. A label, once given, never changes."""

    def __init__(self, missing: str = "x") -> None:
        self.missing = missing
        self.of: dict[str | None, str] = {}

    def __call__(self, value: str | None) -> str:
        if value not in self.of:
            label = self.missing if value is None else (_NOT_KEYWORD.sub("", value) or "x")
            if label in self.of.values():
                label += hashlib.sha256(("\0" if value is None else value).encode()).hexdigest()[:8]
            self.of[value] = label
        return self.of[value]


class DataFiles:
    """The Psych-DS data files, one open CSV writer per file name, written row by row."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        self._open: dict[str, tuple[IO[str], Any]] = {}
        self.rows: dict[str, int] = {}
        self.columns: dict[str, tuple[str, ...]] = {}

    def write(self, name: str, columns: tuple[str, ...], cells: Sequence[Any]) -> None:
        if name not in self._open:
            f = open(self.directory / name, "w", encoding="utf-8", newline="")  # noqa: SIM115 - closed in close()
            writer = csv.writer(f)
            writer.writerow(columns)
            self._open[name], self.rows[name], self.columns[name] = (f, writer), 0, columns
        # numbers and strings as they are (the bulk of a step row), the rest as the CSV tables write it
        self._open[name][1].writerow([c if type(c) in _PLAIN else cell(c) for c in cells])
        self.rows[name] += 1

    def close(self) -> None:
        for f, _ in self._open.values():
            f.close()
        self._open.clear()


def data_file_name(study: str, subject: str, task: str, condition: str) -> str:
    """A data file's name from its keyword labels."""
    return f"study-{study}_subject-{subject}_task-{task}_condition-{condition}_data.csv"


def write_description(root: Path, study: Study, data: DataFiles) -> dict[str, dict[str, Any]]:
    """Write `psychds/dataset_description.json` (every column of `data`'s files) and `psychds/README.md`
    under `root`; returns what the manifest says of each file, by path relative to `root`, in order."""
    used: dict[str, None] = {}
    for columns in data.columns.values():
        used.update(dict.fromkeys(columns))
    variables = []
    for name in used:
        description, unit = VARIABLES[name]
        variable = {"@type": "PropertyValue", "name": name, "description": description}
        if unit is not None:
            variable["unitText"] = unit
        variables.append(variable)
    description = {
        "@context": "https://schema.org",
        "@type": "Dataset",
        "schemaVersion": PSYCHDS_SCHEMA_VERSION,
        "name": f"Treasure Hunt Lab study {study.name}",
        "description": (
            f"Participants' data of the study {study.name!r} (id {study.id}), exported "
            "from the Treasure Hunt Lab store: the passive two-stimulus task (task-passive, one row "
            "per trial; condition: the participant's deadline group) and the active first-person "
            "treasure hunt (task-active, one row per step with the outcome of the test made in it; "
            "task-hunts, one row per hunt with its metrics; condition: the episode's condition). "
            "Subjects are named by opaque ids."
        ),
        "identifier": study.id,
        "keywords": ["treasure hunt", "active perception", "satisficing", "decision making"],
        "dateCreated": utcnow().isoformat(),
        "variableMeasured": variables,
    }
    rel = "psychds/dataset_description.json"
    (root / rel).write_text(json.dumps(description, indent=2) + "\n", encoding="utf-8")
    # Psych-DS 1.0.0 recommends a README at the dataset's root (a warning without one)
    readme = "psychds/README.md"
    (root / readme).write_text(
        f"# {description['name']}\n\n{description['description']}\n\n"
        "Each data file's columns are described in dataset_description.json (variableMeasured). "
        "The export's manifest.json (one folder up) maps each keyword label back to the store's value.\n",
        encoding="utf-8",
    )
    return {rel: {"variables": len(variables)}, readme: {}}


def passive_cells(
    session: SessionSummary, group: str | None, cue_names: list[str], t: PassiveTrialRecord
) -> list[Any]:
    return [
        session.participant_id,
        group,
        session.id,
        t.id,
        t.phase,
        t.block,
        t.trial,
        cue_names,
        t.left_cues,
        t.right_cues,
        t.correct_side,
        t.response,
        t.correct,
        t.rt_ms,
        t.deadline_ms,
        t.timed_out,
        t.feedback,
        t.interrupted,
        t.server_ms,
        t.late,
        t.rt_flag,
        t.client_response,
        t.draw,
    ]


def outcome_cells(row: dict[str, Any]) -> list[Any]:
    """A step row's `OUTCOME_COLUMNS` (all empty for the most steps, which test nothing)."""
    outcome = row.get("outcome") or {}
    return [outcome.get(name.removeprefix("outcome_")) for name in OUTCOME_COLUMNS]
