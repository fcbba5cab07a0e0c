"""Reading the logs a fit takes: episode logs (`sim.log`, several episodes a file) and passive logs
(`sim.passive_log`, one a file), each refused in one line naming the file (and the line) when it is not
what the analysis reads.
"""

from __future__ import annotations

from pathlib import Path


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


def load_passive_logs(paths: list[Path]) -> list:
    """The passive logs (`sim.passive_log`) of the given files, one per file. A trial the fit cannot use
    (`strategies.fit.passive.check_trial`: an unknown phase, a deadline that is not positive, a response
    on a timed-out or interrupted trial) is a ValueError naming the file, its line and the value."""
    from sim.passive_log import read_passive_log
    from strategies.fit.passive import check_trial

    logs = []
    for path in paths:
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
