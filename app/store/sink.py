"""The live log sink: `sim.log` rows in, committed in batches.

An `EpisodeSink` takes one episode's rows (header first, then steps in k order, then an end row) through
`write(row)`, the way `sim.runner.run_episode` writes them, and stores `sim.log.dumps(row)` for each. A row
is committed

- at most `flush_after_s` (1 s) after it was written: the store's `Flusher` thread looks every
  `flush_after_s / 10` and commits a sink whose oldest pending row is about to reach that age (so a paused
  run's last rows get there too);
- at once when it is an end row, and at `close()`.

`write` only checks and buffers the row (it never waits for the database, except at an end row), so the
thread that runs the episode is not slowed by commits. A failed commit keeps the rows pending: the flusher
tries again and logs the failure once; an end row's or `close()`'s commit raises it.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from dataclasses import dataclass
from typing import Any

from sqlalchemy import insert, update
from sqlalchemy.orm import Session

from app.store.models import DecisionRow, EpisodeRow, StepRow
from app.store.rows import RowError, decision_columns, end_reason, episode_columns, step_columns
from sim.log import dumps

log = logging.getLogger(__name__)

Transaction = Callable[[], AbstractContextManager[Session]]


@dataclass(frozen=True)
class _Pending:
    kind: str  # "header" | "step" | "end"
    text: str
    columns: dict[str, Any]
    decision: dict[str, Any] | None = None


class EpisodeSink:
    """Stores one episode of a session (made by `Store.episode_sink`); usable as `run_episode`'s `log=`."""

    def __init__(self, transaction: Transaction, flusher: Flusher, session_id: str, index: int) -> None:
        self.session_id = session_id
        self.index = index
        self._transaction = transaction
        self._flusher = flusher
        self._lock = threading.Lock()  # guards the pending rows and the row checks: held only briefly
        self._flush_lock = threading.Lock()  # one commit at a time, in row order
        self._pending: list[_Pending] = []
        self._oldest: float | None = None  # time.monotonic() of the oldest pending row
        self._rows = 0  # rows accepted so far
        self._steps = 0
        self._ended = False
        self._closed = False
        self._episode_id: int | None = None  # set once the header is committed
        self._failed = False
        flusher.add(self)

    @property
    def episode_id(self) -> int | None:
        return self._episode_id

    def write(self, row: Mapping[str, Any]) -> None:
        text = dumps(row)  # now: the caller may reuse the mapping
        kind = row.get("type")
        try:
            with self._lock:
                if self._closed:
                    raise ValueError("write to a closed episode sink")
                if self._ended:
                    raise ValueError("row after the end row")
                if self._rows == 0 and kind != "header":
                    raise ValueError(f"the first row must be a header, got type {kind!r}")
                if kind == "header":
                    if self._rows:
                        raise ValueError("a second header row")
                    pending = _Pending("header", text, episode_columns(row))
                elif kind == "step":
                    columns = step_columns(row)
                    if columns["k"] != self._steps:
                        raise ValueError(f"expected step k={self._steps}, got k={columns['k']}")
                    pending = _Pending("step", text, columns, decision_columns(row))
                    self._steps += 1
                elif kind == "end":
                    pending = _Pending("end", text, {"end_reason": end_reason(row)})
                    self._ended = True
                else:
                    raise ValueError(f"unknown row type {kind!r}")
                self._rows += 1
                self._pending.append(pending)
                if self._oldest is None:
                    self._oldest = time.monotonic()
        except RowError as exc:
            raise ValueError(f"episode {self.index} of session {self.session_id}: {exc}") from None
        if kind == "end":
            self.flush()

    def flush(self) -> None:
        """Commit the pending rows now."""
        with self._flush_lock:
            with self._lock:
                batch, oldest = self._pending, self._oldest
                self._pending, self._oldest = [], None
            if not batch:
                return
            try:
                self._episode_id = self._commit(batch)
            except BaseException:
                with self._lock:  # back in front of the rows written meanwhile, to be tried again
                    self._pending[:0] = batch
                    self._oldest = oldest
                raise

    def flush_if_older_than(self, age_s: float) -> None:
        """The flusher's call: commit when the oldest pending row is `age_s` old; never raises."""
        with self._lock:
            due = self._oldest is not None and time.monotonic() - self._oldest >= age_s
        if not due:
            return
        try:
            self.flush()
        except Exception:
            if not self._failed:
                log.exception(
                    "episode %d of session %s: commit failed; will retry", self.index, self.session_id
                )
            self._failed = True
        else:
            self._failed = False

    def close(self) -> None:
        """Commit what is pending; the sink takes no more rows. Closing twice is harmless."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        try:
            self.flush()
        finally:
            self._flusher.discard(self)

    def __enter__(self) -> EpisodeSink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _commit(self, batch: list[_Pending]) -> int:
        episode_id = self._episode_id
        with self._transaction() as session:
            steps, decisions = [], []
            ended: _Pending | None = None
            for row in batch:
                if row.kind == "header":
                    episode = EpisodeRow(
                        session_id=self.session_id,
                        index=self.index,
                        header_row=row.text,
                        steps=0,
                        **row.columns,
                    )
                    session.add(episode)
                    session.flush()
                    episode_id = episode.id
                elif row.kind == "step":
                    steps.append({"episode_id": episode_id, "row": row.text, **row.columns})
                    if row.decision is not None:
                        decisions.append({"episode_id": episode_id, **row.decision})
                else:
                    ended = row
            assert episode_id is not None  # the header is the first row of the first batch
            if steps:
                session.execute(insert(StepRow), steps)
            if decisions:
                session.execute(insert(DecisionRow), decisions)
            values: dict[str, Any] = {"steps": EpisodeRow.steps + len(steps)}
            if ended is not None:
                values.update(end_row=ended.text, **ended.columns)
            session.execute(update(EpisodeRow).where(EpisodeRow.id == episode_id).values(**values))
        return episode_id


class Flusher:
    """The store's background thread that commits the rows sinks have held for `after_s`."""

    def __init__(self, after_s: float) -> None:
        if not after_s > 0:
            raise ValueError(f"flush_after_s must be > 0, got {after_s!r}")
        self.after_s = after_s
        self._tick = after_s / 10
        self._sinks: set[EpisodeSink] = set()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def add(self, sink: EpisodeSink) -> None:
        with self._lock:
            if self._stop.is_set():
                raise RuntimeError("the store is closed")
            self._sinks.add(sink)
            if self._thread is None:
                self._thread = threading.Thread(
                    target=self._run, name="treasurehunt-store-flusher", daemon=True
                )
                self._thread.start()

    def discard(self, sink: EpisodeSink) -> None:
        with self._lock:
            self._sinks.discard(sink)

    def open_sinks(self) -> list[EpisodeSink]:
        with self._lock:
            return list(self._sinks)

    def stop(self) -> None:
        with self._lock:
            self._stop.set()
            thread = self._thread
        if thread is not None:
            thread.join()

    def _run(self) -> None:
        # A row written just after a look waits one tick more: look for rows one tick short of the age.
        while not self._stop.wait(self._tick):
            for sink in self.open_sinks():
                sink.flush_if_older_than(self.after_s - self._tick)
