"""Reading the logs a fit takes: episode logs (`sim.log`, several episodes a file) and passive logs
(`sim.passive_log`, one a file), each refused in one line naming the file (and the line) when it is not
what the analysis reads.

`load_fit_episodes` gives the episodes a fit uses and, counted with the reason, the ones it skips rather
than failing the whole run on them (`skip_reason`): an episode with no steps, one cut short (a server
crash; a person's hunt stopped before its end by a reload or by the server, or with no end row), and
whatever the analysis cannot read (`fog`: an episode not under fog). A robot's episode stopped by a step
limit (`run --max-steps`, `bench`) is fitted as it is: that stop is the experimenter's choice. Each
episode keeps its `Label` (participant, group, condition) when it came from a study (`study:ID`, an export
folder).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.commands.fit.progress import FitProgress

# the end reasons of an episode that ran to its own end (sim.episode): time up, every target classified
OWN_ENDS = ("time_up", "all_classified")
PERSON_AGENT = "keyboard"  # the agent name of every hunt a person played (strategies.keyboard)
CONSOLE_PARTICIPANTS = 12  # more participants than this: their rows are in the JSON document only


@dataclass(frozen=True)
class FitEpisode:
    """An episode a fit reads: its log, where it came from (a file, or a study's participant) and label."""

    log: Any  # sim.log.EpisodeLog; None for a skipped episode (its reason is kept, not its steps)
    source: str
    label: Any = None  # app.exports.study_logs.Label, or None for a plain log file


@dataclass(frozen=True)
class FitEpisodes:
    used: tuple[FitEpisode, ...]
    skipped: tuple[tuple[FitEpisode, str], ...]  # (episode, reason)

    def skipped_document(self) -> dict[str, Any]:
        """What was skipped and why, for the fit's JSON document."""
        return {
            "n_episodes": len(self.used) + len(self.skipped),
            "n_used": len(self.used),
            "n_skipped": len(self.skipped),
            "by_reason": dict(Counter(reason for _, reason in self.skipped)),
            "episodes": [
                {"source": e.source, "reason": reason, **label_cells(e.label)} for e, reason in self.skipped
            ],
        }

    def skipped_line(self) -> str | None:
        """One console line on what was skipped, or None when nothing was."""
        if not self.skipped:
            return None
        counts = Counter(reason for _, reason in self.skipped)
        why = "; ".join(f"{n} {reason}" for reason, n in counts.most_common())
        return f"skipped {len(self.skipped)} of {len(self.used) + len(self.skipped)} episodes: {why}"

    def participants_document(self) -> list[dict[str, Any]]:
        """Per participant of a study (labelled episodes only): group, episodes used and skipped."""
        rows: dict[tuple, dict[str, Any]] = {}
        for e, reason in [*((e, None) for e in self.used), *self.skipped]:
            if e.label is None:
                continue
            key = (e.label.study, e.label.participant)
            row = rows.setdefault(
                key,
                {"study": key[0], "participant": key[1], "group": e.label.group, "used": 0, "skipped": 0},
            )
            row["used" if reason is None else "skipped"] += 1
        return list(rows.values())


def by_participant(found: Any, counts: Callable[[int, Any], Mapping[str, Any]]) -> list[dict[str, Any]]:
    """One row per labelled participant of the used episodes (study, participant, group, n_episodes), with
    `counts(i, episode)` of each of their episodes added up: a number adds, a mapping adds key by key."""
    out: dict[tuple, dict[str, Any]] = {}
    for i, one in enumerate(found.used):
        if one.label is None:
            continue
        key = (one.label.study, one.label.participant)
        row = out.setdefault(
            key,
            {"study": key[0], "participant": key[1], "group": one.label.group, "n_episodes": 0},
        )
        row["n_episodes"] += 1
        for name, value in counts(i, one).items():
            if isinstance(value, Mapping):
                into = row.setdefault(name, {})
                for k, n in value.items():
                    into[k] = into.get(k, 0) + n
            else:
                row[name] = row.get(name, 0) + value
    return list(out.values())


def by_group(participants: list[dict[str, Any]], sums: tuple[str, ...]) -> list[dict[str, Any]]:
    """The participants' rows (each with study, participant, group) summed per study and group over the
    `sums` fields, with the number of participants."""
    out: dict[tuple, dict[str, Any]] = {}
    for row in participants:
        group = out.setdefault(
            (row["study"], row["group"]),
            {"study": row["study"], "group": row["group"], "n_participants": 0, **dict.fromkeys(sums, 0)},
        )
        group["n_participants"] += 1
        for key in sums:
            group[key] += row[key]
    return list(out.values())


def label_cells(label: Any) -> dict[str, Any]:
    """A label's fields (participant, group, ...), all None for an unlabelled log file."""
    if label is None:
        return {"study": None, "participant": None, "session": None, "group": None, "episode": None}
    cells = label.as_dict()
    cells.pop("condition")
    return cells


def skip_reason(log: Any) -> str | None:
    """Why a fit skips this episode, or None when it is fitted (see the module docstring)."""
    end = (log.end or {}).get("reason")
    if not log.steps:
        return f"no steps (ended {end})" if end else "no steps"
    if end == "crashed":
        return "cut by a crash of the server"
    person = (log.header.get("agent") or {}).get("name") == PERSON_AGENT
    if person and end is None:
        return "no end row (still running, or cut off)"
    if person and end not in OWN_ENDS:
        return f"stopped before its end ({end}: a reload, or the server stopping the hunt)"
    return None


def load_fit_episodes(
    paths: list[Path],
    labels: dict | None = None,
    reject: Callable[[Any], str | None] | None = None,
    progress: FitProgress | None = None,
) -> FitEpisodes:
    """Every episode of the files, split into those a fit uses and those it skips, with the reason
    (`skip_reason`, then `reject`: the analysis' own). `labels` maps a file to its study label. None used:
    a ValueError saying what was skipped, or that the files hold no episode."""
    labels = labels or {}
    if (total_mb := _mb_beyond(paths, MAX_EPISODE_LOG_BYTES)) is not None:
        raise ValueError(
            f"the episode logs given are {total_mb:.0f} MB in all; the money, lag and fog fits read at "
            f"most {MAX_EPISODE_LOG_BYTES / 1e6:.0f} MB at once (they hold the parsed episodes, ~7 MB a MB "
            "of log: a paper-protocol study of 100 participants, 302 MB of hunts, took 2.2 GB; so that is "
            "~330 such participants): fit the participants in parts (study:ID --participants ...)"
        )
    used, skipped = [], []
    for path in (progress or FitProgress(None)).over(paths, "reading logs", "file", whose(paths, labels)):
        logs = load_episode_logs([path])
        label = labels.get(path)
        for i, log in enumerate(logs):
            if label is not None:
                source = f"study {label.study}: {label.describe()}"
            else:
                source = f"{path}" if len(logs) == 1 else f"{path} (episode {i + 1})"
            reason = skip_reason(log) or (reject(log) if reject is not None else None)
            if reason is None:
                used.append(FitEpisode(log, source, label))
            else:  # counted and named, its steps not kept
                skipped.append((FitEpisode(None, source, label), reason))
    out = FitEpisodes(tuple(used), tuple(skipped))
    if not used:
        if not skipped:
            raise ValueError(f"{', '.join(map(str, paths))}: no episodes in the given files")
        if len(skipped) == 1:
            e, reason = skipped[0]
            raise ValueError(f"{e.source}: the episode was skipped ({reason}): nothing to fit")
        raise ValueError(f"every episode was skipped ({out.skipped_line()}): nothing to fit")
    return out


def load_episode_logs(paths: list[Path]) -> list:
    """Every episode of the given JSON Lines files (a file may hold several: `export` writes a session's
    episodes one after another), in order; a file that is not an episode log is a ValueError naming it."""
    from app.store.rows import read_jsonl

    logs = []
    for path in paths:
        if _first_row_type(path) == "passive_header":
            raise ValueError(f"{path}: a passive-task log; this analysis reads episode logs")
        logs.extend(episode.log for episode in read_jsonl(path).episodes)
    return logs


def whose(paths: Sequence[Path], labels: Mapping | None) -> list[str | None]:
    """The participant of each file (None for a plain log file), for a progress bar per participant."""
    labels = labels or {}
    return [labels[p].participant if p in labels else None for p in paths]


def _mb_beyond(paths: Sequence[Path], limit_bytes: int) -> float | None:
    """The files' total size in MB when it is beyond `limit_bytes` (a fit refuses them), else None."""
    total = sum(Path(p).stat().st_size for p in paths)
    return total / 1e6 if total > limit_bytes else None


# What the episode fits read at once (they hold every parsed episode: ~7 bytes a byte of log, measured on
# the paper protocol's hunts by benchmarks/bench_fit_study.py); the limit keeps that near 7 GB
MAX_EPISODE_LOG_BYTES = 1_000_000_000

# What `fit passive` reads at once: its trials are held in memory while it fits, ~4 bytes per byte of log
# (a 100 MB log: 517 MB resident, docs/results.md); the limit keeps that near 2 GB
MAX_PASSIVE_LOG_BYTES = 500_000_000


def load_passive_logs(
    paths: list[Path], labels: Mapping | None = None, progress: FitProgress | None = None
) -> list:
    """The passive logs (`sim.passive_log`) of the given files, one per file. A trial the fit cannot use
    (`strategies.fit.passive.check_trial`: an unknown phase, a deadline that is not positive, a response
    on a timed-out or interrupted trial) is a ValueError naming the file, its line and the value."""
    from sim.passive_log import read_passive_log
    from strategies.fit.passive import check_trial

    if (total_mb := _mb_beyond(paths, MAX_PASSIVE_LOG_BYTES)) is not None:
        raise ValueError(
            f"the passive logs given are {total_mb:.0f} MB in all; fit passive reads at most "
            f"{MAX_PASSIVE_LOG_BYTES / 1e6:.0f} MB at once (its memory grows ~4 MB a MB of log: 100 MB took "
            "517 MB; a paper-protocol participant's log is ~0.2 MB, so that is ~2,500 participants): fit the "
            "participants in parts (study:ID --participants ...)"
        )
    logs = []
    for path in (progress or FitProgress(None)).over(paths, "reading logs", "file", whose(paths, labels)):
        log = read_passive_log(path)
        lines = None
        for i, trial in enumerate(log.trials):
            problem = check_trial(trial)
            if problem is not None:
                lines = lines or _row_lines(path)
                raise ValueError(f"{path}:{lines[i + 1]}: {problem}")
        logs.append(log)
    return logs


def _row_lines(path: Path) -> list[int]:
    """The line number of each non-blank line (the rows `read_passive_log` reads, in order)."""
    with open(path, encoding="utf-8") as f:
        return [n for n, line in enumerate(f, 1) if line.strip()]


def _first_row_type(path: Path) -> str | None:
    import json

    with open(path, encoding="utf-8", errors="replace") as f:
        for line in f:
            if line.strip():
                try:
                    row = json.loads(line)
                except json.JSONDecodeError:
                    return None
                return row.get("type") if isinstance(row, dict) else None
    return None
