"""`study_results(store, study_id, cache)`: a study's results, read from the store as participants finish.

Who counts is who the study export writes (`app.exports.study_logs.study_people`): not deleted, not
excluded, not pilots; the counts say how many were left out and why.

| part | one row per | from |
|---|---|---|
| `people` | the study | participants and their events: entered, consented, finished, excluded, pilots left |
|  |  | out, deleted, interrupted (a trial left by a reload, a hunt cut), device warnings (a device |
|  |  | check's verdict not `pass`), attention failures (an attention check answered wrong), time taken |
| `passive` | group × phase × deadline | the passive trials: trials, answered, timed out (share), accuracy |
|  |  | of the answered ones with a 95 % Wilson interval, response-time quartiles; `rts`: every RT |
| `hunts` | hunt | its participant, group, condition family (none, money, fog, fog+money), world, seed, |
|  |  | attempt, end reason, `sim.metrics` of its log and its largest lag behind real time (`max_lag_s`; |
|  |  | `slowed_hunts` counts those past the protocol's `max_hunt_lag_s`); `paths` its true poses (at most |
|  |  | `PATH_POINTS`, evenly taken) |

A hunt that has ended never changes, so its summary is kept in `ResultsCache` (one per app, on its state)
and its steps are read from the store once; a running hunt is read again each time.
"""

from __future__ import annotations

import hashlib
import json
import math
import statistics
import threading
from collections import OrderedDict
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from app.exports.study_logs import max_hunt_lag_s, session_group, study_people, study_sessions
from app.exports.tables import study_trial_cells, with_lag
from app.store import Store
from app.store.table_rows import TableRows
from sim.metrics import ETA_MIN_D_M, MetricsAccumulator

PATH_POINTS = 300  # poses kept per hunt for the trajectory plots: a 10 min hunt at 10 Hz is 6,000
CUT_END_REASONS = ("stopped", "crashed")
CONDITION_ORDER = ("none", "money", "fog", "fog+money")
PASSIVE_COLUMNS = (
    "group",
    "phase",
    "deadline_ms",
    "trials",
    "answered",
    "timed_out",
    "timed_out_share",
    "accuracy",
    "accuracy_low",
    "accuracy_high",
    "rt_q25_ms",
    "rt_median_ms",
    "rt_q75_ms",
)
HUNT_METRICS = ("N_v", "correct", "D_m", "J", "B_bits", "eta_v", "eta_B", "eta_J", "time_s", "contact_s")
HUNT_COLUMNS = (
    "participant_id",
    "group",
    "session_id",
    "episode",
    "condition",
    "condition_name",
    "scenario_id",
    "seed",
    "attempt",
    "end_reason",
    "n_targets",
    *HUNT_METRICS,
    "short_path",
    "max_lag_s",  # the largest lag behind real time of its steps (None: a log without it)
)


@dataclass(frozen=True)
class HuntSummary:
    """One hunt: its row (`HUNT_COLUMNS` but the participant's) and its path."""

    cells: Mapping[str, Any]
    path_xy: tuple[tuple[float, float], ...]


class ResultsCache:
    """Summaries of hunts that have ended, by the store's episode row id (bounded: the oldest go first)."""

    def __init__(self, max_hunts: int = 100_000) -> None:
        self._lock = threading.Lock()
        self._hunts: OrderedDict[int, HuntSummary] = OrderedDict()
        self._max = max_hunts

    def get(self, episode_id: int) -> HuntSummary | None:
        with self._lock:
            return self._hunts.get(episode_id)

    def put(self, episode_id: int, summary: HuntSummary) -> None:
        with self._lock:
            self._hunts[episode_id] = summary
            while len(self._hunts) > self._max:
                self._hunts.popitem(last=False)


@dataclass
class StudyResults:
    study_id: str
    study_name: str
    people: dict[str, Any]
    passive: list[dict[str, Any]]
    rts: dict[tuple[str, str, str], list[float]]  # (group, phase, deadline) -> response times [ms]
    hunts: list[dict[str, Any]]  # `HUNT_COLUMNS`
    hunt_paths: list[tuple[tuple[float, float], ...]] = field(default_factory=list)  # one per hunt, in order
    # the latest `treasurehunt compare` of the study (a `robots` job): robots on the hunts' worlds, or None
    robots: dict[str, Any] | None = None

    def as_dict(self) -> dict[str, Any]:
        return {
            "study": {"id": self.study_id, "name": self.study_name},
            "people": self.people,
            "passive": self.passive,
            "hunts": self.hunts,
            "robots": None if self.robots is None else {k: v for k, v in self.robots.items() if k != "hunts"},
        }

    def fingerprint(self) -> str:
        """What every plot is drawn from, hashed: equal fingerprints draw equal plots (a plot's image is kept
        until its study's results change). A path is summed up by its length and last point: it only grows."""
        drawn = {
            **self.as_dict(),
            "rts": sorted((list(k), v) for k, v in self.rts.items()),
            "paths": [(len(p), p[-1] if p else None) for p in self.hunt_paths],
        }
        text = json.dumps(drawn, sort_keys=True, default=str, separators=(",", ":"))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()


def condition_family(condition: Mapping[str, Any]) -> str:
    """none, money, fog or fog+money: a header's condition without its budget or radius."""
    fog, money = bool(condition.get("fog")), condition.get("money") not in (None, False)
    return "fog+money" if fog and money else "fog" if fog else "money" if money else "none"


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float | None, float | None]:
    """The 95 % Wilson score interval of a proportion (None, None without trials)."""
    if n == 0:
        return None, None
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


def _quartiles(values: Sequence[float]) -> tuple[float | None, float | None, float | None]:
    if not values:
        return None, None, None
    if len(values) == 1:
        return values[0], values[0], values[0]
    q1, q2, q3 = statistics.quantiles(values, n=4, method="inclusive")
    return q1, q2, q3


def _deadline(value: float | None) -> str:
    return "none" if value is None else f"{value:g}"


def study_results(store: Store, study_id: str, cache: ResultsCache | None = None) -> StudyResults:
    """The study's results (the module docstring). An unknown study raises `UnknownStudy`."""
    study = store.get_study(study_id)
    everyone = store.list_participants(study_id)
    people = study_people(everyone)
    included = {p.id: p for p in people.included}
    sessions = [s for s in study_sessions(store, study_id) if s.participant_id in included]
    events = [e for e in store.participant_events(study_id=study_id) if e.participant_id in included]

    interrupted: set[str] = set()
    rts: dict[tuple[str, str, str], list[float]] = {}
    cells: dict[tuple[str, str, str], list[int]] = {}  # trials, answered, timed out, correct
    by_session = {s.id: s for s in sessions}
    with store.tables(list(by_session)) as rows:  # one read: every trial, then every hunt
        for t in rows.passive_trials():
            session = by_session[t.session_id]
            pid = session.participant_id
            assert pid is not None
            if t.interrupted:
                interrupted.add(pid)
                continue
            group = str(session_group(session, included[pid]))
            key = (group, t.phase, _deadline(t.deadline_ms))
            counts = cells.setdefault(key, [0, 0, 0, 0])
            counts[0] += 1
            if t.timed_out or t.response is None:
                counts[2] += int(t.timed_out)
            else:
                counts[1] += 1
                counts[3] += int(t.response == t.correct_side)
                if t.rt_ms is not None:
                    rts.setdefault(key, []).append(float(t.rt_ms))
        hunts, paths = _hunts(rows, by_session, included, cache or ResultsCache())
    passive = []
    for key in sorted(cells, key=lambda k: (k[0], k[1] != "training", k[2])):
        trials, answered, timed_out, correct = cells[key]
        low, high = wilson(correct, answered)
        q1, q2, q3 = _quartiles(sorted(rts.get(key, [])))
        passive.append(
            dict(
                zip(
                    PASSIVE_COLUMNS,
                    (
                        *key,
                        trials,
                        answered,
                        timed_out,
                        timed_out / trials if trials else None,
                        correct / answered if answered else None,
                        low,
                        high,
                        q1,
                        q2,
                        q3,
                    ),
                    strict=True,
                )
            )
        )

    interrupted.update(h["participant_id"] for h in hunts if h["end_reason"] in CUT_END_REASONS)
    device_warnings, attention_failures = set(), set()
    for e in events:
        if e.kind == "device" and e.data.get("verdict") not in (None, "pass"):
            device_warnings.add(e.participant_id)
        elif e.kind == "attention" and not e.data.get("correct"):
            attention_failures.add(e.participant_id)
    taken = sorted(
        (p.finished_at - (p.consented_at or p.created_at)).total_seconds() / 60
        for p in included.values()
        if p.finished_at is not None
    )
    q1, q2, q3 = _quartiles(taken)
    summary = {
        "entered": len(people.listed),
        "consented": sum(p.consented_at is not None for p in people.listed),
        "included": len(included),
        "finished": sum(p.finished_at is not None for p in included.values()),
        "excluded": len(people.excluded),
        "pilots_left_out": people.n_pilots_left_out,
        "deleted": people.n_deleted,
        "interrupted": len(interrupted),
        "device_warnings": len(device_warnings),
        "attention_failures": len(attention_failures),
        "time_taken_min": {"q25": q1, "median": q2, "q75": q3, "n": len(taken)},
        "hunts": len(hunts),
        # hunts that fell behind real time beyond the protocol's max_hunt_lag_s (an overloaded server)
        "slowed_hunts": sum((h["max_lag_s"] or 0.0) > max_hunt_lag_s(study.protocol) for h in hunts),
        "passive_trials": sum(c[0] for c in cells.values()),
    }
    return StudyResults(
        study.id,
        study.name,
        summary,
        passive,
        rts,
        hunts,
        hunt_paths=paths,
        robots=latest_robots(store, study.id),
    )


def latest_robots(store: Store, study_id: str) -> dict[str, Any] | None:
    """The robots of the study's latest done `robots` job (app.commands.compare's document): which job, when,
    the strategies, their means per condition family and each hunt's metrics; None without such a job."""
    job = store.latest_done_fit_job(study_id, "robots")
    if job is None or not job.files or "fit.json" not in job.files:
        return None
    doc = json.loads(job.files["fit.json"])
    return {
        "job": job.id,
        "finished_at": job.finished_at.isoformat() if job.finished_at else None,
        "strategies": doc.get("strategies", []),
        "n_hunts": len(doc.get("hunts", [])),
        "families": doc.get("families", {}),
        "hunts": doc.get("hunts", []),
    }


def _hunts(
    rows: TableRows, by_session: Mapping[str, Any], included: Mapping[str, Any], cache: ResultsCache
) -> tuple[list[dict[str, Any]], list[tuple[tuple[float, float], ...]]]:
    """Every hunt of these sessions, in session and episode order, summarised (ended ones once, cached)."""
    episodes = list(rows.episodes())
    known = {e.id: cache.get(e.id) for e in episodes if e.end_row is not None}  # taken once: may be evicted
    todo = {e.id: e for e in episodes if known.get(e.id) is None}
    fresh: dict[int, tuple[dict[str, Any], MetricsAccumulator, list[tuple[float, float]]]] = {}
    lags: dict[int, float | None] = {}
    for e in todo.values():
        header = json.loads(e.header_row)
        start = header.get("start_pose") or [0.0, 0.0]
        fresh[e.id] = (header, MetricsAccumulator(header), [(float(start[0]), float(start[1]))])
    for episode_id, text in rows.step_texts(list(todo)):
        _, acc, path = fresh[episode_id]
        row = json.loads(text)
        acc.add(row)
        path.append((float(row["pose"][0]), float(row["pose"][1])))
        lags[episode_id] = with_lag(lags.get(episode_id), row)
    hunts, paths = [], []
    for e in episodes:
        summary = known.get(e.id)
        if summary is None:
            header, acc, path = fresh[e.id]
            m = acc.metrics(e.end_reason)
            _, _, attempt = study_trial_cells(header)
            cells = {
                "session_id": e.session_id,
                "episode": e.index,
                "condition": condition_family(header.get("condition") or {}),
                "condition_name": e.condition,
                "scenario_id": e.scenario_id,
                "seed": str(e.seed),  # whole: a browser's JSON numbers keep 53 bits
                "attempt": attempt,
                "end_reason": e.end_reason,
                "n_targets": m.n_targets,
                **{name: getattr(m, name) for name in HUNT_METRICS},
                "short_path": m.D_m < ETA_MIN_D_M,
                "max_lag_s": lags.get(e.id),
            }
            step = max(1, math.ceil(len(path) / PATH_POINTS))
            summary = HuntSummary(
                cells, tuple(path[::step]) + ((path[-1],) if (len(path) - 1) % step else ())
            )
            if e.end_row is not None:
                cache.put(e.id, summary)
        session = by_session[e.session_id]
        pid = session.participant_id
        group = session_group(session, included[pid])
        hunts.append({"participant_id": pid, "group": group, **summary.cells})
        paths.append(summary.path_xy)
    return hunts, paths
