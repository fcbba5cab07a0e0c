"""The study export's JSON Lines logs (app.exports.study): `episodes/` and `passive/`.

- an episode's log is its stored lines byte for byte, what `Store.export_jsonl` writes for it (which
  `sim.log.read_log` reads like any robot's): a session's log cut at each header row (`episode_lines`);
- a session's passive log is `Store.passive_log` as `sim.passive_log.write_passive_log` writes it.
"""

from __future__ import annotations

import io
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from app.store import Store
from sim.passive_log import PassiveLog, write_passive_log


@dataclass(frozen=True)
class EpisodeLines:
    """One episode's stored lines: its header row first, its end row last when it has one."""

    lines: Sequence[str]
    header: dict[str, Any]
    steps: Sequence[str]  # the step rows' lines
    end_reason: str | None  # the end row's reason (None: no end row)


def row_type(line: str, kind: str) -> Any:
    """The row's type when the line may be a `kind` row (most lines are steps: not parsed here)."""
    if f'"{kind}"' not in line:
        return None
    row = json.loads(line)
    return row.get("type") if isinstance(row, dict) else None


def episode_lines(store: Store, session_id: str) -> list[EpisodeLines]:
    """The session's log exactly as `export_jsonl` writes it, cut at each header row into episodes."""
    buffer = io.StringIO(newline="")
    store.export_jsonl(session_id, buffer)
    lines = buffer.getvalue().split("\n")[:-1]
    starts = [i for i, line in enumerate(lines) if row_type(line, "header") == "header"]
    stops = [*starts[1:], len(lines)] if starts else []
    out = []
    for start, stop in zip(starts, stops, strict=True):
        end_reason = None
        if stop - start > 1 and row_type(lines[stop - 1], "end") == "end":  # only the last row can be
            end_reason = json.loads(lines[stop - 1]).get("reason")
            stop_steps = stop - 1
        else:
            stop_steps = stop
        header = json.loads(lines[start])
        out.append(EpisodeLines(lines[start:stop], header, lines[start + 1 : stop_steps], end_reason))
    return out


def write_lines(path: Path, lines: Sequence[str]) -> None:
    """The lines, each followed by "\\n", as UTF-8 (no newline translation)."""
    with open(path, "w", encoding="utf-8", newline="") as f:
        f.writelines(line + "\n" for line in lines)


def write_passive(path: Path, log: PassiveLog) -> None:
    write_passive_log(path, log.header, log.trials)
