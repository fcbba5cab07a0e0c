"""The event log: one schema for human sessions and robot runs, written as JSON Lines.

A log is a header row, one row per step, and an end row:

    {"type": "header", "schema": "treasurehunt.log/1", "software": {...}, "scenario": {...},
     "condition": {...}, "seed": 1, "agent": {"name": ..., "params": {...}}, "dt_s": 0.1, "known_map": false,
     "start_pose": [x, y, θ], "targets": [{"id", "position_m", "class", "features"}], "model": {...}}
    {"type": "step", "k": 0, "t_s": 0.1, "pose": [x, y, θ], "odometry": [x, y, θ] | null,
     "action": {"v_mps": ..., "w_radps": ..., "v_applied_mps": ..., "w_applied_radps": ..., "clipped": false},
     "test": {"kind": "observe", "target": "t03", "feature": null} | {"kind": "classify", ...} | null,
     "outcome": {"accepted": true, "code": null, "reason": null, "feature": "shape", "value": "cube",
                 "true_value": "cube", "label": null, "correct": null, "info_bits": 0.19,
                 "entropy_drop_bits": 0.28} | null,
     "visible": ["t03"], "active": ["t03"], "J": 1, "B": 0.19, "mode": "interact", "contact": false}
    {"type": "end", "k": 812, "t_s": 81.2, "reason": "all_classified" | "time_up" | "stopped"}

Each step row describes the step from t_k to t_{k+1}: the action chosen at t_k and the state after it.
`v_mps`/`w_radps` are what the agent asked for, `*_applied_*` what the body did after clipping.
The header holds the hidden truth (classes, features) for analysis: logs are the experimenter's data and
never reach a participant. Rows are plain JSON values, so a store can take them unchanged.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import sim
from sim.episode import Episode, StepResult
from sim.interface import Classify, Observe
from sim.world import Scenario

SCHEMA = "treasurehunt.log/1"


def header_row(
    episode: Episode, agent_name: str, agent_params: Mapping[str, Any] | None = None
) -> dict[str, Any]:
    """The header of an episode that has been reset."""
    sc = episode.scenario
    model = sc.model
    truth = episode.truth
    res = episode.resolved
    return {
        "type": "header",
        "schema": SCHEMA,
        "software": {"name": "treasurehunt", "version": sim.__version__},
        "scenario": {"id": sc.id, "content_hash": sc.content_hash, "n_targets": sc.n_targets},
        "condition": {
            "name": episode.condition.name,
            "time": episode.condition.time,
            "money": episode.condition.money,
            "fog": episode.condition.fog,
            "horizon_s": res.horizon_s,
            "budget": res.budget,
            "fog_radius_m": res.fog_radius_m,
        },
        "seed": episode.seed,
        "agent": {"name": agent_name, "params": dict(agent_params or {})},
        "body": {
            "kind": sc.agent.kind,
            "radius_m": sc.agent.radius_m,
            "max_speed_mps": sc.agent.max_speed_mps,
            "max_turn_rate_radps": sc.agent.max_turn_rate_radps,
        },
        "dt_s": sc.dt_s,
        "known_map": episode.known_map,
        "start_pose": list(episode.start_pose),  # drawn from the seed under a start_region
        "targets": [
            {
                "id": t.id,
                "position_m": [spec.x_m, spec.y_m],
                "class": model.class_variable.values[t.class_index],
                "features": {
                    f.name: f.values[v] for f, v in zip(model.features, t.feature_indices, strict=True)
                },
            }
            for t, spec in zip(truth, sc.targets, strict=True)
        ],
        "model": model.to_spec(),
    }


def logged_scenario(scenario: Scenario, header: Mapping[str, Any]) -> Scenario:
    """`scenario` as the logged episode ran on it, for replaying the log: from the header's `start_pose`
    (a study's hunt draws it from a start region its scenario file lacks, so the seed alone does not give
    it back; a log without one keeps the scenario's start) and under the logged horizon and budget (a
    study trial sets its own: a 30 s hunt on a 600 s scenario). The content hash stays the scenario's."""
    import dataclasses

    from sim.conditions import Condition

    start = header.get("start_pose")
    if start is not None:
        pose = tuple(float(v) for v in start)
        if len(pose) != 3 or not all(math.isfinite(v) for v in pose):
            raise ValueError(f"the log header's start_pose {start!r} is not [x_m, y_m, theta_rad]")
        if pose != tuple(scenario.start_pose) or scenario.start_region is not None:
            scenario = dataclasses.replace(scenario, start_pose=pose, start_region=None)
    condition = header.get("condition") or {}
    if "name" not in condition:
        return scenario
    resolved = Condition.parse(condition["name"]).resolve(scenario)
    limits = scenario.limits
    horizon_s = condition.get("horizon_s")
    if horizon_s is not None and horizon_s != resolved.horizon_s:
        field_name = "time_pressure_horizon_s" if condition.get("time") else "horizon_s"
        limits = dataclasses.replace(limits, **{field_name: float(horizon_s)})
    budget = condition.get("budget")
    if condition.get("money") and budget is not None and budget != resolved.budget:
        limits = dataclasses.replace(limits, budget=int(budget))
    return scenario if limits is scenario.limits else dataclasses.replace(scenario, limits=limits)


def step_row(result: StepResult) -> dict[str, Any]:
    a = result.action
    test = a.test
    if isinstance(test, Observe):
        test_row = {"kind": "observe", "target": test.target_id, "feature": test.feature}
    elif isinstance(test, Classify):
        test_row = {"kind": "classify", "target": test.target_id, "label": test.label}
    else:
        test_row = None
    outcome_row = None
    if result.outcome is not None:
        o, t = result.outcome, result.truth
        outcome_row = {
            "accepted": o.accepted,
            "code": o.code,
            "reason": o.reason,
            "feature": o.feature,
            "value": o.value,
            "true_value": t.true_value if t else None,
            "label": o.label,
            "correct": t.correct if t else None,
            "info_bits": t.info_bits if t else 0.0,
            "entropy_drop_bits": t.entropy_drop_bits if t else None,
        }
    obs = result.observation
    return {
        "type": "step",
        "k": result.k,
        "t_s": result.t_s,
        "pose": list(result.pose),
        "odometry": list(obs.pose) if obs.pose_frame == "odometry" else None,
        "action": {
            "v_mps": result.requested.speed_mps,
            "w_radps": result.requested.turn_rate_radps,
            "v_applied_mps": a.speed_mps,
            "w_applied_radps": a.turn_rate_radps,
            "clipped": result.clipped,
        },
        "test": test_row,
        "outcome": outcome_row,
        "visible": list(result.visible_ids),
        "active": list(result.active_ids),
        "J": result.spent,
        "B": result.information_bits,
        "mode": a.mode,
        "contact": result.contact,
    }


def end_row(k: int, t_s: float, reason: str) -> dict[str, Any]:
    return {"type": "end", "k": k, "t_s": t_s, "reason": reason}


def dumps(row: Mapping[str, Any]) -> str:
    # Floats are written with repr, so reading a log back gives the very same numbers.
    return json.dumps(row, separators=(",", ":"), allow_nan=False)


class JsonlWriter:
    """Writes rows as JSON Lines to a path or an open text file; flushes each row (nothing is lost)."""

    def __init__(self, target: str | Path | IO[str]) -> None:
        if isinstance(target, str | Path):
            self._file: IO[str] = open(target, "w", encoding="utf-8")  # noqa: SIM115 - closed in close()
            self._owned = True
        else:
            self._file = target
            self._owned = False

    def write(self, row: Mapping[str, Any]) -> None:
        self._file.write(dumps(row) + "\n")
        self._file.flush()

    def close(self) -> None:
        if self._owned:
            self._file.close()

    def __enter__(self) -> JsonlWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@dataclass
class MemoryLog:
    """Rows kept in a list (for tests, batch runs and the replay strategy)."""

    rows: list[dict[str, Any]] = field(default_factory=list)

    def write(self, row: Mapping[str, Any]) -> None:
        self.rows.append(dict(row))

    def close(self) -> None:
        pass


class LogFormatError(ValueError):
    """A log file is not a valid treasurehunt log: the message names the file and line."""


@dataclass(frozen=True)
class EpisodeLog:
    header: dict[str, Any]
    steps: list[dict[str, Any]]
    end: dict[str, Any] | None

    @property
    def rows(self) -> list[dict[str, Any]]:
        return [self.header, *self.steps, *([self.end] if self.end else [])]


def parse_rows(rows: Iterable[Mapping[str, Any]], source: str = "<log>") -> EpisodeLog:
    """Check the row sequence of one episode and split it into header, steps and end."""
    it: Iterator[Mapping[str, Any]] = iter(rows)
    header = next(it, None)
    if header is None:
        raise LogFormatError(f"{source}: empty log (the run wrote nothing)")
    if header.get("type") != "header":
        raise LogFormatError(f"{source}: line 1: expected a header row, got {header!r:.80}")
    if header.get("schema") != SCHEMA:
        raise LogFormatError(
            f"{source}: line 1: unsupported schema {header.get('schema')!r}; expected {SCHEMA!r}"
        )
    steps: list[dict[str, Any]] = []
    end = None
    for line, row in enumerate(it, start=2):
        kind = row.get("type")
        if end is not None:
            raise LogFormatError(f"{source}: line {line}: row after the end row")
        if kind == "step":
            if row.get("k") != len(steps):
                raise LogFormatError(
                    f"{source}: line {line}: expected step k={len(steps)}, got k={row.get('k')!r}"
                )
            steps.append(dict(row))
        elif kind == "end":
            end = dict(row)
        else:
            raise LogFormatError(f"{source}: line {line}: unknown row type {kind!r}")
    return EpisodeLog(dict(header), steps, end)


def read_log(path: str | Path) -> EpisodeLog:
    """Read one episode's JSON Lines log. A file that is not UTF-8 text, a line that is not a JSON object
    and an empty file are `LogFormatError`s naming the file (and line); a missing file is `open`'s OSError."""
    rows = []
    with open(path, encoding="utf-8") as f:
        try:
            for line_no, line in enumerate(f, start=1):
                if not line.strip():
                    continue
                try:
                    row = json.loads(line)
                except json.JSONDecodeError as exc:
                    raise LogFormatError(f"{path}: line {line_no}: invalid JSON: {exc.msg}") from None
                if not isinstance(row, dict):
                    raise LogFormatError(f"{path}: line {line_no}: expected a JSON object, got {row!r:.80}")
                rows.append(row)
        except UnicodeDecodeError:
            raise LogFormatError(f"{path}: not UTF-8 text (a treasurehunt log is JSON Lines)") from None
    return parse_rows(rows, str(path))
