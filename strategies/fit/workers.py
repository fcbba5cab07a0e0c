"""Worker processes that each hold a contiguous chunk of a list, for fits that map over the same items
many times (`fit_adaptive` scores every episode's heuristic segments once per K tried).

`ChunkWorkers(items, jobs)` forks `jobs` processes; each inherits its chunk at the fork (nothing is pickled
on the way in: an episode's replayed observations are megabytes), and `map(fn, *args)` returns
`[fn(item, *args) for item in items]` in order, each worker computing its chunk — only `fn` (a module-level
function, pickled by reference), `args` and the results cross the pipes. With `jobs == 1`, or where `fork`
is not available, it maps in this process. A worker's exception is raised here with its traceback's text;
a worker that dies is a RuntimeError. Use it as a context manager: the workers end at its exit.

`DaskChunks(items, client)` is the same on a Dask cluster: each worker of the client's cluster holds a chunk
as an actor (the items pickled to it once — a fit's replayed episode travels as its log and scenario and is
replayed there, `strategies.fit.fog.ReplayedEpisode.__reduce__`), and `map` runs on every chunk where it
lives. The client is the caller's (opened and closed by the command that was given the scheduler).
"""

from __future__ import annotations

import abc
import contextlib
import multiprocessing
import traceback
from collections.abc import Callable, Sequence
from typing import Any, Self


def _serve(conn, chunk: Sequence[Any]) -> None:
    while True:
        request = conn.recv()
        if request is None:
            return
        fn, args = request
        try:
            conn.send((True, [fn(item, *args) for item in chunk]))
        except BaseException as exc:  # sent back, to be raised in the parent
            conn.send((False, f"{type(exc).__name__}: {exc}\n{traceback.format_exc()}"))


class _ClosedAtExit(abc.ABC):
    @abc.abstractmethod
    def close(self) -> None: ...

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class ChunkWorkers(_ClosedAtExit):
    def __init__(self, items: Sequence[Any], jobs: int) -> None:
        if jobs < 1:
            raise ValueError(f"jobs must be >= 1, got {jobs}")
        self._items = list(items)
        self._workers: list[tuple[Any, Any]] = []
        jobs = min(jobs, len(self._items))
        if jobs <= 1 or "fork" not in multiprocessing.get_all_start_methods():
            return
        ctx = multiprocessing.get_context("fork")
        for chunk in _chunks(self._items, jobs):
            parent, child = ctx.Pipe()
            process = ctx.Process(target=_serve, args=(child, chunk), daemon=True)
            process.start()
            child.close()
            self._workers.append((parent, process))

    @property
    def jobs(self) -> int:
        return max(1, len(self._workers))

    def map(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        if not self._workers:
            return [fn(item, *args) for item in self._items]
        for conn, _ in self._workers:
            conn.send((fn, args))
        out: list[Any] = []
        failure = None
        for conn, process in self._workers:  # every reply is read, so that the pipes stay in step
            try:
                ok, value = conn.recv()
            except EOFError:
                process.join(timeout=5)  # reaped, so that its exit code is known
                ok, value = False, f"worker process {process.pid} ended (exit code {process.exitcode})"
            if ok:
                out.extend(value)
            elif failure is None:
                failure = value
        if failure is not None:
            raise RuntimeError(f"a fit worker failed: {failure}")
        return out

    def close(self) -> None:
        for conn, process in self._workers:
            with contextlib.suppress(BrokenPipeError, OSError):  # a worker that died already
                conn.send(None)
            conn.close()
            process.join(timeout=5)
            if process.is_alive():
                process.kill()
        self._workers = []


def _chunks(items: Sequence[Any], n: int) -> list[list[Any]]:
    size, extra = divmod(len(items), n)
    out, start = [], 0
    for w in range(n):
        stop = start + size + (1 if w < extra else 0)
        out.append(list(items[start:stop]))
        start = stop
    return out


class _HeldChunk:
    """A chunk on a Dask worker (an actor: its state stays there between calls)."""

    def __init__(self, items: list[Any]) -> None:
        self.items = items

    def map(self, fn: Callable[..., Any], args: tuple) -> list[Any]:
        return [fn(item, *args) for item in self.items]


class DaskChunks(_ClosedAtExit):
    def __init__(self, items: Sequence[Any], client: Any) -> None:
        items = list(items)
        workers = sorted(client.scheduler_info()["workers"])
        if not workers:
            raise ValueError("the Dask cluster has no workers")
        n = max(1, min(len(workers), len(items)))
        futures = [  # all submitted before any is waited for: the workers unpickle (replay) at once
            client.submit(_HeldChunk, chunk, actor=True, workers=[worker], pure=False)
            for chunk, worker in zip(_chunks(items, n), workers, strict=False)
        ]
        self._actors = [(future, future.result()) for future in futures]

    @property
    def jobs(self) -> int:
        return len(self._actors)

    def map(self, fn: Callable[..., Any], *args: Any) -> list[Any]:
        calls = [actor.map(fn, args) for _, actor in self._actors]
        out: list[Any] = []
        failure = None
        for call in calls:  # every call is waited for, so that none is still running at the next
            try:
                out.extend(call.result())
            except Exception as exc:  # the worker's exception, or its loss
                failure = failure or f"{type(exc).__name__}: {exc}"
        if failure is not None:
            raise RuntimeError(f"a fit worker on Dask failed: {failure}")
        return out

    def close(self) -> None:
        for future, _ in self._actors:
            future.release()
        self._actors = []
