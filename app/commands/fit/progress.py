"""A fit's progress: a bar per stage on stderr (tqdm, shown when stderr is a terminal) and, with
`--progress FILE`, a JSON line per update appended to FILE, which the web app's fit jobs read
(`app.results.jobs`):

    {"stage": "reading logs", "unit": "file", "done": 3, "total": 12, "items": ["P1", "P1", "P2", ...]}

`total` is null when a stage does not know it ahead (a search over a grid of unknown size); `items`, on a
stage's first line only, names whose each unit is (the participant, where the loop goes by participant),
so that a reader can draw a bar per participant: the first `done` units are finished. Lines are written at
most every `MIN_INTERVAL_S`, and always at a stage's start and end.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any, TypeVar

T = TypeVar("T")
MIN_INTERVAL_S = 0.25


class FitProgress:
    def __init__(self, path: Path | None) -> None:
        self.path = path

    @classmethod
    def of(cls, args: Any) -> FitProgress:
        """The progress of a `fit` command's run (its `--progress`; none for callers without it)."""
        return cls(getattr(args, "progress", None))

    def over(
        self, iterable: Iterable[T], stage: str, unit: str, items: Sequence[str | None] | None = None
    ) -> Iterator[T]:
        """Iterate, reporting each element done."""
        elements = list(iterable)
        with self.counter(stage, unit, len(elements), items) as count:
            for element in elements:
                yield element
                count(1)

    def counter(
        self, stage: str, unit: str, total: int | None = None, items: Sequence[str | None] | None = None
    ) -> _Stage:
        """A stage counted by hand: `with progress.counter(...) as count: ... count(n)`."""
        return _Stage(self.path, stage, unit, total, items)


class _Stage:
    def __init__(self, path, stage, unit, total, items) -> None:
        self.path, self.stage, self.unit, self.total = path, stage, unit, total
        self.items = None if items is None else [None if i is None else str(i) for i in items]
        self.done, self.written_at, self.bar = 0, 0.0, None

    def __enter__(self):
        from tqdm import tqdm

        self.bar = tqdm(
            total=self.total, desc=self.stage, unit=self.unit, file=sys.stderr, leave=False, disable=None
        )
        self._write(first=True)
        return self

    def __call__(self, n: int = 1) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        if time.monotonic() - self.written_at >= MIN_INTERVAL_S:
            self._write()

    def __exit__(self, *exc: object) -> None:
        if exc[0] is None:
            self._write()
        if self.bar is not None:
            self.bar.close()

    def _write(self, first: bool = False) -> None:
        if self.path is None:
            return
        line: dict[str, Any] = {
            "stage": self.stage,
            "unit": self.unit,
            "done": self.done,
            "total": self.total,
        }
        if first and self.items is not None:
            line["items"] = self.items
        with open(self.path, "a", encoding="utf-8") as f:
            f.write(json.dumps(line) + "\n")
        self.written_at = time.monotonic()


def read_progress(path: Path) -> list[dict[str, Any]]:
    """The stages a progress file reports, in the order they began, each as its last line says (with the
    items of its first). A line cut short by a write in progress is left for the next read."""
    stages: dict[str, dict[str, Any]] = {}
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return []
    for raw in text.splitlines():
        try:
            line = json.loads(raw)
        except json.JSONDecodeError:
            continue
        if not isinstance(line, dict) or not isinstance(line.get("stage"), str):
            continue
        before = stages.get(line["stage"], {})
        stages[line["stage"]] = {**before, **line}
    return list(stages.values())
