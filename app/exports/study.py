"""`export_study(store, study_id, out_dir)`: everything a study recorded, in one new folder, for analysis.

`out_dir` must not exist or be empty. It receives:

- `manifest.json`: the study (id, name, protocol); each participant session with its files; every file
  with its bytes and SHA-256 and its `rows` (CSV, the header row not counted) or `lines` (JSON Lines);
  the Psych-DS keyword labels; counts, notes and warnings (among them each participant with more
  interruptions than the protocol's `max_interruptions`); `ended_by_crash`: every episode a crash of the
  server cut (end reason `crashed`, its session, participant and file); `slowed_hunts`: every hunt whose
  steps fell behind real time beyond the protocol's `max_hunt_lag_s` (each step row's `lag_s`), warned.
- `csv/`: `app.exports.tables.export_csv` of the study's sessions (sessions, episodes, steps, decisions,
  passive_trials), `participants.csv` (`PARTICIPANT_COLUMNS`, the last of them `interruptions`: how many
  passive trials a reload left unanswered and hunts were cut before their end (`stopped`), then
  `PARTICIPANT_SUMMARY_COLUMNS` made from their events) and `participant_events.csv` (`EVENT_COLUMNS`:
  device checks, fullscreen changes, attention answers scored, debrief comments, each stamped by the
  server).

Pilot participants (the experimenter's previews) and their sessions are left out unless `include_pilot`;
the manifest counts those left out.
- `psychds/`: a Psych-DS dataset, `dataset_description.json` (`variableMeasured`: every column of every
  data file, as PropertyValue objects) and `data/study-X_subject-Y_task-Z_condition-W_data.csv`, one file
  per participant and task: `task-passive` (condition: the group) holds the passive trials
  (`PASSIVE_COLUMNS`), `task-active` (condition: the episode's condition) the step rows with the outcome
  of the test made in each (`ACTIVE_COLUMNS`), `task-hunts` (condition: the episode's condition) one row
  per hunt with its metrics (`HUNT_COLUMNS`) (app.exports.psychds).
- `episodes/<subject>_<session>_<index>_<condition>.jsonl`: each episode's event log, its stored lines
  byte for byte (what `Store.export_jsonl` writes for it), which `sim.log.read_log` reads like any robot's.
- `passive/<subject>_<session>.jsonl`: each session's passive trials as a passive log
  (`Store.passive_log`), its header made from the session's `meta` (`passive_cues`, `prior`, `group`).
  (The episode and passive logs: app.exports.jsonl.)

Exclusion and withdrawal: an excluded participant's sessions and events are left out of every file (csv/
tables, psychds/, episodes/, passive/); `participants.csv` and the manifest's `excluded` list them, with
when, by whom and why. A participant whose data were deleted (a withdrawal) is in no file; the manifest
counts them. The manifest's `hidden_draws` says how each trial's hidden truth was drawn and how to redraw it
from the exported `draw` keys and seeds.

A participant is named by the store's opaque id only: `external_pid` and the recruitment parameters are
never written. As a guard, the finished export is searched for every participant's external_pid (and
recruitment value) of `GUARDED_PID_CHARS` or more characters
(as text and as a JSON string body); a hit fails the export with a `ValueError` naming the file (shorter
ids are not searched: they occur by chance in numbers and hex ids).

Psych-DS keyword values are letters and digits only (`app.exports.psychds.KeywordLabels`);
`manifest.json` maps each label back to its value. The episode and passive log file names use the same
labels.

Only sessions with a participant get per-participant files (psychds/, episodes/, passive/); every session
of the study is in csv/. A study with no sessions exports empty tables and an empty `psychds/data/` (not a
valid Psych-DS dataset: that needs a data file), and says so in the manifest's notes.

The folder appears whole or not at all: it is written under a temporary name beside `out_dir` and renamed
at the end. Each table is read in a transaction of its own, so a study exported while participants play
may differ between files by the rows committed in between (each file's counts are in the manifest): export
a closed study for the final data set.
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import secrets
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import sim
from app.exports.jsonl import episode_lines, write_lines, write_passive
from app.exports.psychds import (
    ACTIVE_COLUMNS,
    HUNT_COLUMNS,
    PASSIVE_COLUMNS,
    DataFiles,
    KeywordLabels,
    data_file_name,
    outcome_cells,
    passive_cells,
    write_description,
)
from app.exports.study_logs import max_hunt_lag_s, session_group, study_people, study_sessions
from app.exports.tables import cell, export_csv, metric_cells, row_cells, study_trial_cells, with_lag
from app.store import Store
from app.store.models import utcnow
from app.store.records import NoPassiveLog, Participant, SessionSummary, Study, UnknownStudy
from app.study.protocol import DEFAULT_MAX_INTERRUPTIONS
from sim.metrics import MetricsAccumulator
from sim.passive_log import PassiveLog

MANIFEST_FORMAT = "treasurehunt.study-export/1"
GUARDED_PID_CHARS = 8
PARTICIPANT_COLUMNS = (
    "id",
    "group",
    "created_at",
    "consented_at",
    "finished_at",
    "completion_code",  # their own, when the protocol gives one each (`completion.per_participant`)
    "excluded_at",
    "excluded_by",
    "excluded_reason",
    "pilot",
    # from their sessions: passive trials left unanswered by a reload and hunts cut before their end (end
    # reason `stopped`: a reload, or the process running it lost); empty for an excluded participant
    "interruptions",
)
CUT_HUNT_END_REASONS = ("stopped",)
# per participant, from their events: attention checks right / asked, the last device check's verdict
PARTICIPANT_SUMMARY_COLUMNS = (
    "attention_correct",
    "attention_checks",
    "device_verdict",
    "fullscreen_exits",
    "reentries",  # consent agreed again by someone enrolled (a re-roll tried, or a second device)
    "second_pages",  # the study opened in another tab or browser while a page held it (app.study.runner)
    "page_takeovers",  # ... and continued there
)
EVENT_COLUMNS = ("id", "participant_id", "kind", "step", "created_at", "data")
HIDDEN_DRAWS = {
    "secret": "each participant has a 128-bit secret (Python secrets.token_bytes(16)), kept in the store "
    "and never sent to the participant's browser",
    "key": "each draw has a 128-bit key: BLAKE2b over the draw's label keyed with the secret, digest_size=16 "
    "(32 hex digits); numpy draws from np.random.default_rng(np.random.SeedSequence(int(key, 16)))",
    "passive": "a passive trial's key is its `draw` (csv/passive_trials.csv, passive/*.jsonl, psychds/): its "
    "pair is strategies.stimuli.draw_trial(CueValidityTable(), ..., left_is_treasure=correct_side == 'left', "
    "rng=that generator); the side (the design cell) is balanced in each block by a key of its own; a "
    "repeat of an interrupted trial reuses its first attempt's key and so shows the same pair (data from "
    "runners before this rule drew a repeat under the key of its own attempt)",
    "active": "a hunt's seed (episodes.csv, the log header's seed) is its key as an integer: "
    "sim.episode.Episode(scenario, condition, seed) redraws the world's classes and features, the "
    "recognition noise and, under the protocol's start_region, the start pose (the header's start_pose)",
}
_CHUNK_BYTES = 4 << 20


@dataclass(frozen=True)
class StudyExport:
    """The paths an export wrote (under `out_dir`), and its warnings (also in the manifest)."""

    out_dir: Path
    manifest: Path
    csv: tuple[Path, ...]
    psychds: tuple[Path, ...]  # dataset_description.json, then the data files
    episodes: tuple[Path, ...]
    passive: tuple[Path, ...]
    warnings: tuple[str, ...]
    counts: Mapping[str, int]

    @property
    def paths(self) -> tuple[Path, ...]:
        return (self.manifest, *self.csv, *self.psychds, *self.episodes, *self.passive)


def export_study(
    store: Store, study_id: str, out_dir: str | Path, *, include_pilot: bool = False
) -> StudyExport:
    """Write the study's data into `out_dir` (see the module's docstring). An unknown study raises
    `UnknownStudy` before anything is written; a non-empty `out_dir` is a `ValueError`. Pilot
    participants (the experimenter's previews) and their sessions are left out unless `include_pilot`."""
    study = next((s for s in store.list_studies() if s.id == study_id), None)
    if study is None:
        raise UnknownStudy(study_id)
    out = Path(out_dir)
    final = out.resolve()
    if final.exists() and (not final.is_dir() or any(final.iterdir())):
        raise ValueError(f"export folder {str(out)!r} exists and is not an empty folder; name a new one")
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp = final.parent / f".{final.name}.partial-{secrets.token_hex(4)}"
    tmp.mkdir()
    try:
        written = _Export(store, study, tmp, include_pilot=include_pilot).run()
        if final.exists():
            final.rmdir()
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise

    def paths(rel: Sequence[str]) -> tuple[Path, ...]:
        return tuple(out / r for r in rel)

    return StudyExport(
        out_dir=out,
        manifest=out / "manifest.json",
        csv=paths(written["csv"]),
        psychds=paths(written["psychds"]),
        episodes=paths(written["episodes"]),
        passive=paths(written["passive"]),
        warnings=tuple(written["warnings"]),
        counts=written["counts"],
    )


class _Export:
    def __init__(self, store: Store, study: Study, root: Path, *, include_pilot: bool = False) -> None:
        self.store, self.study, self.root = store, study, root
        everyone: list[Participant] = store.list_participants(study.id)
        self.guarded = [
            v
            for p in everyone
            for v in (p.external_pid, *(p.recruitment or {}).values())
            if isinstance(v, str) and v
        ]
        people = study_people(everyone, include_pilot=include_pilot)  # the same as a fit's study:ID
        self.n_deleted = people.n_deleted
        self.participants = list(people.listed)
        pilots = {p.id for p in everyone if p.pilot and not p.deleted and not include_pilot}
        self.pilots_left_out = people.n_pilots_left_out
        self.excluded = {p.id: p for p in people.excluded}
        left_out = pilots | set(self.excluded)
        self.sessions = [s for s in study_sessions(store, study.id) if s.participant_id not in left_out]
        kept = {p.id for p in self.participants} - left_out
        self.events = [e for e in store.participant_events(study_id=study.id) if e.participant_id in kept]
        self.warnings: list[str] = []
        self.files: dict[str, dict[str, Any]] = {}  # relative path -> what the manifest says of it, in order
        by_id = {p.id: p for p in self.participants}
        self.subject_sessions = [s for s in self.sessions if s.participant_id in by_id]
        self.group = {s.id: session_group(s, by_id[s.participant_id]) for s in self.subject_sessions}
        self.labels = {
            "study": KeywordLabels(),
            "subject": KeywordLabels(),
            "session": KeywordLabels(),
            "group": KeywordLabels(missing="nogroup"),  # the passive files' condition
            "condition": KeywordLabels(),  # the active files' condition
        }
        self.counts = {"passive_trials": 0, "episodes": 0, "steps": 0}
        self.episode_indices: dict[str, list[int]] = {}  # session id -> its episodes' indices (episodes.csv)
        self.max_lag_s = max_hunt_lag_s(self.study.protocol)
        self.slowed: list[dict[str, Any]] = []  # hunts past it (the manifest's `slowed_hunts`)

    def run(self) -> dict[str, Any]:
        for name in ("csv", "psychds/data", "episodes", "passive"):
            (self.root / name).mkdir(parents=True)
        self._csv()
        data = DataFiles(self.root / "psychds" / "data")
        try:
            sessions = [self._session(session, data) for session in self.subject_sessions]
        finally:
            data.close()
        self.files.update(write_description(self.root, self.study, data))
        for name, rows in data.rows.items():
            self.files[f"psychds/data/{name}"] = {"rows": rows}
        orphans = [s.id for s in self.sessions if s.id not in self.group]
        if orphans:
            self.warnings.append(
                f"{len(orphans)} session(s) of the study have no participant of the study: they are in csv/ "
                f"only, not in psychds/, episodes/ or passive/: {', '.join(orphans)}"
            )
        counts = {
            "participants": len(self.participants),
            "excluded_participants": len(self.excluded),
            "deleted_participants": self.n_deleted,
            "sessions": len(self.sessions),
            "participant_sessions": len(self.subject_sessions),
            "pilot_participants_left_out": self.pilots_left_out,
            "participant_events": len(self.events),
            **self.counts,
        }
        self._manifest(sessions, counts)
        _guard(self.root, self.guarded)
        by_kind: dict[str, list[str]] = {"csv": [], "psychds": [], "episodes": [], "passive": []}
        for rel in self.files:
            by_kind[rel.split("/", 1)[0]].append(rel)
        return {**by_kind, "warnings": self.warnings, "counts": counts}

    # -- csv/ ------------------------------------------------------------------------------------------

    def _csv(self) -> None:
        directory = self.root / "csv"
        paths = export_csv(self.store, directory, [s.id for s in self.sessions])
        summary = _event_summary(self.events)
        interruptions = self._interruptions()
        with open(directory / "participants.csv", "w", encoding="utf-8", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(PARTICIPANT_COLUMNS + PARTICIPANT_SUMMARY_COLUMNS)
            for p in self.participants:
                mine = summary.get(p.id, {})
                writer.writerow(
                    [
                        cell(interruptions.get(p.id) if c == "interruptions" else getattr(p, c))
                        for c in PARTICIPANT_COLUMNS
                    ]
                    + [
                        cell(mine.get(c, 0 if c != "device_verdict" else None))
                        for c in PARTICIPANT_SUMMARY_COLUMNS
                    ]
                )
        with open(directory / "participant_events.csv", "w", encoding="utf-8", newline="") as f:
            writer = csv.writer(f)
            writer.writerow(EVENT_COLUMNS)
            for e in self.events:
                cells = (e.id, e.participant_id, e.kind, e.step, e.created_at.isoformat())
                writer.writerow(
                    [*map(cell, cells), json.dumps(e.data, separators=(",", ":"), sort_keys=True)]
                )
        for rel in [f"csv/{p.name}" for p in paths] + ["csv/participants.csv", "csv/participant_events.csv"]:
            with open(self.root / rel, encoding="utf-8", newline="") as f:
                rows = csv.reader(f)
                header = next(rows)
                if rel == "csv/episodes.csv":  # each session's episode indices, in order
                    listed = list(rows)
                    at = header.index("session_id"), header.index("episode")
                    for row in listed:
                        self.episode_indices.setdefault(row[at[0]], []).append(int(row[at[1]]))
                    self.files[rel] = {"rows": len(listed)}
                else:
                    self.files[rel] = {"rows": sum(1 for _ in rows)}

    def _interruptions(self) -> dict[str, int]:
        """Per participant (excluded ones are not read): passive trials a reload left unanswered, and
        hunts cut before their end; a warning for each above the protocol's `max_interruptions`."""
        counts = {p.id: 0 for p in self.participants if p.id not in self.excluded}
        for session in self.subject_sessions:
            if session.participant_id not in counts:
                continue
            cut_trials = sum(t.interrupted for t in self.store.passive_trials(session.id))
            episodes = self.store.session_detail(session.id).episodes
            cut_hunts = sum(e.end_reason in CUT_HUNT_END_REASONS for e in episodes)
            counts[session.participant_id] += cut_trials + cut_hunts
        limit = _max_interruptions(self.study.protocol)
        over = {pid: n for pid, n in counts.items() if n > limit}
        for pid, n in over.items():
            self.warnings.append(
                f"participant {pid}: {n} interruptions (passive trials left unanswered by a reload, hunts "
                f"cut before their end), more than the protocol's max_interruptions ({limit}): a flaky "
                "connection, or reloads to probe the task; see participants.csv and csv/passive_trials.csv"
            )
        return counts

    # -- one participant session -----------------------------------------------------------------------

    def _session(self, session: SessionSummary, data: DataFiles) -> dict[str, Any]:
        subject = self.labels["subject"](session.participant_id)
        slabel = self.labels["session"](session.id)
        group = self.group[session.id]
        out: dict[str, Any] = {
            "id": session.id,
            "participant": session.participant_id,
            "group": group,
            "created_at": _iso(session.created_at),
            "finished_at": _iso(session.finished_at),
            "passive_cues": session.meta.get("passive_cues"),
            "passive_trials": 0,
            "passive_file": None,
        }
        try:
            log: PassiveLog | None = self.store.passive_log(session.id)
            trials, problem = list(log.trials), None
        except NoPassiveLog as exc:
            log, trials, problem = None, self.store.passive_trials(session.id), exc.reason
        if trials:
            out["passive_trials"] = len(trials)
            self.counts["passive_trials"] += len(trials)
            if log is None:
                self.warnings.append(
                    f"session {session.id}: {len(trials)} passive trial(s) but no passive log ({problem}); "
                    "they are in csv/passive_trials.csv and psychds/"
                )
            else:
                rel = f"passive/{subject}_{slabel}.jsonl"
                write_passive(self.root / rel, log)
                self.files[rel] = {"lines": len(trials) + 1, "trials": len(trials)}
                out["passive_file"] = rel
            name = self._data_name(subject, "passive", self.labels["group"](group))
            cue_names = [str(c.get("name")) for c in _cue_table(session.meta) or []]
            for t in trials:
                data.write(name, PASSIVE_COLUMNS, passive_cells(session, group, cue_names, t))
        out["episodes"] = self._episodes(session, subject, slabel, data)
        return out

    def _episodes(
        self, session: SessionSummary, subject: str, slabel: str, data: DataFiles
    ) -> list[dict[str, Any]]:
        episodes = episode_lines(self.store, session.id)
        indices = self.episode_indices.get(session.id, [])
        if len(indices) < len(episodes):  # an episode began after episodes.csv was read: ask again
            indices = [e.index for e in self.store.session_detail(session.id).episodes]
        indices = indices[: len(episodes)]
        if len(indices) != len(episodes):
            raise RuntimeError(f"session {session.id}: {len(episodes)} episode logs, {len(indices)} episodes")
        out = []
        for index, episode in zip(indices, episodes, strict=True):
            header = episode.header
            condition = (header.get("condition") or {}).get("name")
            label = self.labels["condition"](None if condition is None else str(condition))
            rel = f"episodes/{subject}_{slabel}_{index}_{label}.jsonl"
            write_lines(self.root / rel, episode.lines)
            name = self._data_name(subject, "active", label)
            scenario = (header.get("scenario") or {}).get("id")
            prefix = [session.participant_id, session.id, index, scenario, condition]
            metrics = MetricsAccumulator(header)
            lag: float | None = None
            for line in episode.steps:
                row = json.loads(line)
                metrics.add(row)
                lag = with_lag(lag, row)
                cells = row_cells(session.id, index, row)[2:]  # after session_id and episode
                data.write(name, ACTIVE_COLUMNS, [*prefix, *cells, *outcome_cells(row)])
            steps = len(episode.steps)
            data.write(
                self._data_name(subject, "hunts", label),
                HUNT_COLUMNS,
                [
                    session.participant_id,
                    self.group[session.id],
                    session.id,
                    index,
                    scenario,
                    condition,
                    header.get("seed"),
                    *study_trial_cells(header),
                    episode.end_reason,
                    steps,
                    *metric_cells(metrics.metrics(episode.end_reason)),
                    lag,
                    slowed := lag is not None and lag > self.max_lag_s,
                ],
            )
            if slowed:
                self.slowed.append(
                    {"session": session.id, "participant": session.participant_id, "index": index,
                     "max_lag_s": lag, "file": rel}
                )  # fmt: skip
            self.files[rel] = {"lines": len(episode.lines), "steps": steps}
            self.counts["episodes"] += 1
            self.counts["steps"] += steps
            out.append(
                {
                    "index": index,
                    "condition": condition,
                    "steps": steps,
                    "end_reason": episode.end_reason,
                    "file": rel,
                }
            )
        return out

    def _data_name(self, subject: str, task: str, condition: str) -> str:
        return data_file_name(self.labels["study"](self.study.id), subject, task, condition)

    # -- the manifest ---------------------------------------------------------------------------------

    def _manifest(self, sessions: list[dict[str, Any]], counts: dict[str, int]) -> None:
        notes = []
        if not self.sessions:
            notes.append(
                "the study has no sessions: the tables hold only their header rows and psychds/data/ is "
                "empty (a Psych-DS dataset needs at least one data file)"
            )
        crashed = [  # cut by a crash of the server: their logs stop at the last committed step
            {"session": session["id"], "participant": session["participant"], **episode}
            for session in sessions
            for episode in session.get("episodes", [])
            if episode.get("end_reason") == "crashed"
        ]
        if self.slowed:
            self.warnings.append(
                f"{len(self.slowed)} hunt(s) ran slower than real time: their steps fell more than the "
                f"protocol's max_hunt_lag_s ({self.max_lag_s:g} s) behind (an overloaded server; listed in "
                "'slowed_hunts', column 'slowed' of the hunts tables): the participant moved slower than "
                "they should have"
            )
        if crashed:
            notes.append(
                f"{len(crashed)} episode(s) ended by a crash of the server (end reason 'crashed'; listed in "
                "'ended_by_crash'): each log stops at its last committed step"
            )
        listed = []
        for rel, about in self.files.items():
            size, digest = _size_and_sha256(self.root / rel)
            listed.append({"path": rel, **about, "bytes": size, "sha256": digest})
        manifest = {
            "format": MANIFEST_FORMAT,
            "software": {"name": "treasurehunt", "version": sim.__version__},
            "exported_at": utcnow().isoformat(),
            "study": {
                "id": self.study.id,
                "name": self.study.name,
                "is_open": self.study.is_open,
                "created_at": _iso(self.study.created_at),
                "protocol": self.study.protocol,
            },
            "counts": counts,
            "empty": not self.sessions,
            "notes": notes,
            "warnings": self.warnings,
            # label -> value, for each keyword (group: the passive files' condition)
            "labels": {kind: {v: k for k, v in labels.of.items()} for kind, labels in self.labels.items()},
            "sessions": sessions,
            # left out of every data file; participants.csv lists them too
            "excluded": [
                {
                    "participant": p.id,
                    "excluded_at": _iso(p.excluded_at),
                    "by": p.excluded_by,
                    "reason": p.excluded_reason,
                }
                for p in self.excluded.values()
            ],
            "hidden_draws": HIDDEN_DRAWS,
            "ended_by_crash": crashed,
            "slowed_hunts": self.slowed,
            "files": listed,
        }
        (self.root / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n", encoding="utf-8")


def _event_summary(events: Sequence[Any]) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, Any]] = {}
    for e in events:
        mine = out.setdefault(e.participant_id, {})
        if e.kind == "attention":
            mine["attention_checks"] = mine.get("attention_checks", 0) + 1
            mine["attention_correct"] = mine.get("attention_correct", 0) + bool(e.data.get("correct"))
        elif e.kind == "device":
            mine["device_verdict"] = e.data.get("verdict")
        elif e.kind == "fullscreen" and e.data.get("state") == "exit":
            mine["fullscreen_exits"] = mine.get("fullscreen_exits", 0) + 1
        elif e.kind == "reentry":
            mine["reentries"] = mine.get("reentries", 0) + 1
        elif e.kind == "page":
            column = "page_takeovers" if e.data.get("outcome") == "took over" else "second_pages"
            mine[column] = mine.get(column, 0) + 1
    return out


def _max_interruptions(protocol: Any) -> int:
    """The protocol's `max_interruptions` (its default when the stored document predates it)."""
    value = protocol.get("max_interruptions") if isinstance(protocol, Mapping) else None
    return value if isinstance(value, int) and not isinstance(value, bool) else DEFAULT_MAX_INTERRUPTIONS


def _iso(value: datetime | None) -> str | None:
    return None if value is None else value.isoformat()


def _cue_table(meta: Mapping[str, Any]) -> list[Mapping[str, Any]] | None:
    cues = meta.get("passive_cues")
    return cues if isinstance(cues, list) and all(isinstance(c, Mapping) for c in cues) else None


def _size_and_sha256(path: Path) -> tuple[int, str]:
    digest, size = hashlib.sha256(), 0
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK_BYTES):
            digest.update(chunk)
            size += len(chunk)
    return size, digest.hexdigest()


def _guard(root: Path, external_pids: Sequence[str]) -> None:
    """Fail when any written file holds an external pid (see the module's docstring)."""
    needles: set[bytes] = set()
    for pid in external_pids:
        if len(pid) >= GUARDED_PID_CHARS:
            needles.add(pid.encode("utf-8"))
            needles.add(json.dumps(pid)[1:-1].encode("utf-8"))  # as json.dumps escapes it
    if not needles:
        return
    overlap = max(len(n) for n in needles) - 1
    for path in sorted(p for p in root.rglob("*") if p.is_file()):
        tail = b""
        with open(path, "rb") as f:
            while chunk := f.read(_CHUNK_BYTES):
                window = tail + chunk
                if any(n in window for n in needles):
                    raise ValueError(
                        f"the export would hold a participant's external pid (the recruitment service's id) "
                        f"in {path.relative_to(root)}: it is never exported; find where it was stored "
                        "(a session label or meta, a trial id) and remove it"
                    )
                tail = window[-overlap:] if overlap else b""
