"""The passive-task log: one row schema for the browser task, the store and the fitting code.

A passive log is a header row and one row per trial, as JSON Lines:

    {"type": "passive_header", "schema": "treasurehunt.passive/1", "software": {...},
     "session": "s-…" | null, "participant": "p-…" | null, "study": "…" | null, "group": "moderate" | null,
     "cues": [{"name": "colour", "values": ["blue", "orange"], "validity": 0.8}, ...], "prior": 0.5}
    {"type": "passive_trial", "id": "…", "phase": "training" | "test", "block": 0, "trial": 17,
     "left_cues": [1, 0, 1, 1], "right_cues": [0, 0, 1, 0], "correct_side": "left",
     "response": "left" | "right" | null, "rt_ms": 412.3 | null, "deadline_ms": 750 | null,
     "timed_out": false, "feedback": true, "interrupted": false,
     "draw": "9f1c…" | null, "server_ms": 431.0 | null, "late": false, "rt_flag": null,
     "client_response": null}

Cue vectors follow the header's cue order; value 1 is the cue's second value (`values[1]`), whose
validity is P(treasure | that value alone). `response` is null and `timed_out` true when the deadline
ended the trial; `interrupted` marks a trial the participant left (a reload) before answering. `id` is
made by whoever runs the trial, so a trial sent twice is stored once.
Written by the study runner (older files may lack them; they read as null/false): `draw`, the 128-bit
key (32 hex digits) the trial's stimuli were drawn from; `server_ms`, the server's interval from issuing
the trial to receiving its answer; `late`, the page said it answered in time but the answer came later
than the deadline plus the protocol's network allowance (then `timed_out` is true, `response` null and
the page's answer is `client_response`); `rt_flag`, why the page's `rt_ms` does not fit `server_ms`
(`rt_above_server_interval`, `rt_below_server_interval`), else null.
The header names the cue table the stimuli were drawn from, so a fit needs nothing but the file.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import sim

PASSIVE_SCHEMA = "treasurehunt.passive/1"
SIDES = ("left", "right")
MAX_TRIAL_ID = 128
TRIAL_FIELDS = (
    "id",
    "phase",
    "block",
    "trial",
    "left_cues",
    "right_cues",
    "correct_side",
    "response",
    "rt_ms",
    "deadline_ms",
    "timed_out",
    "feedback",
    "interrupted",
    "draw",
    "server_ms",
    "late",
    "rt_flag",
    "client_response",
)
OPTIONAL_FIELDS = ("interrupted", "draw", "server_ms", "late", "rt_flag", "client_response")
RT_FLAGS = ("rt_above_server_interval", "rt_below_server_interval")


def _int(name: str, value: Any) -> None:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"{name} must be an int >= 0, got {value!r:.40}")


def _ms(name: str, value: Any) -> None:
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be a finite number >= 0 or None, got {value!r:.40}")


def _cues(name: str, value: Any) -> tuple[int, ...]:
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise ValueError(f"{name} must be a list of 0/1, got {value!r:.40}")
    if any(isinstance(c, bool) or not isinstance(c, int) or c not in (0, 1) for c in value):
        raise ValueError(f"{name} must hold only 0 and 1, got {list(value)!r:.40}")
    return tuple(int(c) for c in value)


@dataclass(frozen=True)
class PassiveTrialRecord:
    """One answered (or missed, or interrupted) passive trial. Fields are checked when it is made:
    a `ValueError` names the field, so a row posted by a client is refused before it is stored."""

    id: str
    phase: str
    block: int
    trial: int
    left_cues: tuple[int, ...]
    right_cues: tuple[int, ...]
    correct_side: str
    response: str | None
    rt_ms: float | None
    deadline_ms: float | None
    timed_out: bool
    feedback: bool
    interrupted: bool = False
    draw: str | None = None
    server_ms: float | None = None
    late: bool = False
    rt_flag: str | None = None
    client_response: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.id, str) or not 0 < len(self.id) <= MAX_TRIAL_ID:
            raise ValueError(
                f"trial id must be a string of 1 to {MAX_TRIAL_ID} characters, got {self.id!r:.40}"
            )
        if not isinstance(self.phase, str) or not self.phase:
            raise ValueError(f"phase must be a non-empty string, got {self.phase!r:.40}")
        _int("block", self.block)
        _int("trial", self.trial)
        # frozen: normalise the cue lists to tuples through object.__setattr__
        object.__setattr__(self, "left_cues", _cues("left_cues", self.left_cues))
        object.__setattr__(self, "right_cues", _cues("right_cues", self.right_cues))
        if len(self.left_cues) != len(self.right_cues) or not self.left_cues:
            raise ValueError(
                f"left_cues and right_cues must have the same non-zero length, got "
                f"{len(self.left_cues)} and {len(self.right_cues)}"
            )
        if self.correct_side not in SIDES:
            raise ValueError(f"correct_side must be 'left' or 'right', got {self.correct_side!r:.40}")
        if self.response is not None and self.response not in SIDES:
            raise ValueError(f"response must be 'left', 'right' or None, got {self.response!r:.40}")
        _ms("rt_ms", self.rt_ms)
        _ms("deadline_ms", self.deadline_ms)
        if self.draw is not None and (not isinstance(self.draw, str) or len(self.draw) > MAX_TRIAL_ID):
            raise ValueError(f"draw must be a hex string or None, got {self.draw!r:.40}")
        _ms("server_ms", self.server_ms)
        if self.rt_flag is not None and self.rt_flag not in RT_FLAGS:
            raise ValueError(f"rt_flag must be one of {RT_FLAGS} or None, got {self.rt_flag!r:.40}")
        if self.client_response is not None and self.client_response not in SIDES:
            raise ValueError(
                f"client_response must be 'left', 'right' or None, got {self.client_response!r:.40}"
            )
        for name in ("timed_out", "feedback", "interrupted", "late"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, got {getattr(self, name)!r:.40}")

    @property
    def correct(self) -> bool | None:
        """Whether the response picked the treasure (None when there was no response)."""
        return None if self.response is None else self.response == self.correct_side

    def to_row(self) -> dict[str, Any]:
        row: dict[str, Any] = {"type": "passive_trial"}
        for name in TRIAL_FIELDS:
            value = getattr(self, name)
            row[name] = list(value) if isinstance(value, tuple) else value
        return row

    @classmethod
    def from_row(cls, row: Mapping[str, Any]) -> PassiveTrialRecord:
        """The record of a `passive_trial` row; a missing or unknown field is a `ValueError` naming it."""
        if not isinstance(row, Mapping):
            raise ValueError(f"a passive trial row must be a JSON object, got {row!r:.40}")
        extra = set(row) - set(TRIAL_FIELDS) - {"type"}
        if extra:
            raise ValueError(f"unknown passive trial field(s) {sorted(extra)!r}")
        missing = [name for name in TRIAL_FIELDS if name not in row and name not in OPTIONAL_FIELDS]
        if missing:
            raise ValueError(f"passive trial row lacks field(s) {missing!r}")
        return cls(**{name: row[name] for name in TRIAL_FIELDS if name in row})


def passive_header(
    cues: Sequence[Mapping[str, Any]],
    *,
    prior: float = 0.5,
    session: str | None = None,
    participant: str | None = None,
    study: str | None = None,
    group: str | None = None,
) -> dict[str, Any]:
    """The header row. `cues`: the cue table, in the order of the trials' cue vectors, each
    {"name", "values": [v0, v1], "validity"} (validity = P(treasure | values[1]))."""
    header = {
        "type": "passive_header",
        "schema": PASSIVE_SCHEMA,
        "software": {"name": "treasurehunt", "version": sim.__version__},
        "session": session,
        "participant": participant,
        "study": study,
        "group": group,
        "cues": [
            {"name": str(c["name"]), "values": list(c["values"]), "validity": float(c["validity"])}
            for c in cues
        ],
        "prior": float(prior),
    }
    _check_header(header, "header")
    return header


def _check_header(header: Mapping[str, Any], where: str) -> None:
    if header.get("type") != "passive_header":
        raise ValueError(
            f"{where}: the first row must be a passive_header row, got type {header.get('type')!r}"
        )
    if header.get("schema") != PASSIVE_SCHEMA:
        raise ValueError(f"{where}: schema {header.get('schema')!r} is not {PASSIVE_SCHEMA!r}")
    cues = header.get("cues")
    if not isinstance(cues, list) or not cues:
        raise ValueError(f"{where}: cues must be a non-empty list")
    for i, c in enumerate(cues):
        if not isinstance(c, Mapping) or not {"name", "values", "validity"} <= set(c):
            raise ValueError(f"{where}: cues[{i}] must have name, values and validity")
        v = c["validity"]
        if isinstance(v, bool) or not isinstance(v, int | float) or not 0 < v < 1:
            raise ValueError(f"{where}: cues[{i}].validity must be in (0, 1), got {v!r}")
    prior = header.get("prior")
    if isinstance(prior, bool) or not isinstance(prior, int | float) or not 0 < prior < 1:
        raise ValueError(f"{where}: prior must be in (0, 1), got {prior!r}")


@dataclass(frozen=True)
class PassiveLog:
    """A read passive log: its header (a dict, as written) and its trials in file order."""

    header: Mapping[str, Any]
    trials: tuple[PassiveTrialRecord, ...]
    source: str = ""

    @property
    def n_cues(self) -> int:
        return len(self.header["cues"])


def write_passive_log(
    out: str | Path | IO[str], header: Mapping[str, Any], trials: Iterable[PassiveTrialRecord]
) -> int:
    """Write a header and trials as JSON Lines; returns the number of trials written."""
    _check_header(header, "header")
    n_cues = len(header["cues"])
    lines = [json.dumps(dict(header), separators=(",", ":"))]
    for t in trials:
        if len(t.left_cues) != n_cues:
            raise ValueError(f"trial {t.id!r} has {len(t.left_cues)} cues, the header names {n_cues}")
        lines.append(json.dumps(t.to_row(), separators=(",", ":")))
    text = "\n".join(lines) + "\n"
    if isinstance(out, str | Path):
        Path(out).write_text(text, encoding="utf-8")
    else:
        out.write(text)
    return len(lines) - 1


def _header(row: Any, path: Path, lineno: int) -> Mapping[str, Any]:
    if not isinstance(row, Mapping):
        raise ValueError(f"{path}:{lineno}: the header must be a JSON object")
    if row.get("type") == "header":
        raise ValueError(
            f"{path}: this is an episode log ({row.get('schema')!r}), not a passive log ({PASSIVE_SCHEMA})"
        )
    _check_header(row, f"{path}:{lineno}")
    return row


def _trial(row: Any, path: Path, lineno: int, n_cues: int) -> PassiveTrialRecord:
    if not isinstance(row, Mapping) or row.get("type") != "passive_trial":
        kind = row.get("type") if isinstance(row, Mapping) else type(row).__name__
        raise ValueError(f"{path}:{lineno}: expected a passive_trial row, got {kind!r}")
    try:
        trial = PassiveTrialRecord.from_row(row)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}:{lineno}: {exc}") from None
    if len(trial.left_cues) != n_cues:
        raise ValueError(f"{path}:{lineno}: {len(trial.left_cues)} cues, the header names {n_cues}")
    return trial


def read_passive_log(path: str | Path) -> PassiveLog:
    """Read one passive log. Errors name the file and line: an empty file, another schema (an episode
    log, say), a bad row, or a trial whose cue count differs from the header's."""
    path = Path(path)
    header: Any = None
    n_cues = 0
    trials = []
    with path.open(encoding="utf-8") as fh:  # a row at a time: each trial's dict is dropped once read
        for lineno, line in enumerate(fh, 1):
            if not line.strip():
                continue
            try:
                row = json.loads(line)
            except json.JSONDecodeError as exc:
                raise ValueError(f"{path}:{lineno}: not JSON ({exc.msg})") from None
            if header is None:
                header = _header(row, path, lineno)
                n_cues = len(header["cues"])
                continue
            trials.append(_trial(row, path, lineno, n_cues))
    if header is None:
        raise ValueError(f"{path}: empty file, expected a passive log ({PASSIVE_SCHEMA})")
    return PassiveLog(header=header, trials=tuple(trials), source=str(path))
