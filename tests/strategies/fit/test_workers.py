"""`strategies.fit.workers.ChunkWorkers`: the items held by forked workers, mapped in order, failures
raised here with what went wrong; `DaskChunks`, the same on a Dask cluster."""

from __future__ import annotations

import os

import pytest

from strategies.fit.workers import ChunkWorkers, DaskChunks


def _times(item: int, factor: int) -> tuple[int, int]:
    return item * factor, os.getpid()


def _fails_on_three(item: int) -> int:
    if item == 3:
        raise ValueError("three is not allowed")
    return item


def _dies(item: int) -> int:
    os._exit(7)


def test_map_keeps_the_order_across_workers_and_the_workers_stay_for_the_next_map():
    with ChunkWorkers(range(7), 2) as workers:
        assert workers.jobs == 2
        first = workers.map(_times, 3)
        second = workers.map(_times, 10)
    assert [v for v, _ in first] == [3 * i for i in range(7)]
    assert [v for v, _ in second] == [10 * i for i in range(7)]
    pids = {p for _, p in first}
    assert len(pids) == 2 and os.getpid() not in pids  # two other processes did the work
    assert {p for _, p in second} == pids  # the same ones, holding the same chunks


def test_one_job_or_fewer_items_than_jobs_maps_here():
    with ChunkWorkers([1, 2], 1) as workers:
        assert workers.jobs == 1 and {p for _, p in workers.map(_times, 1)} == {os.getpid()}
    with ChunkWorkers([5], 4) as workers:
        assert workers.map(_times, 2)[0] == (10, os.getpid())
    with pytest.raises(ValueError, match="jobs must be >= 1"):
        ChunkWorkers([1], 0)


def test_a_failing_item_is_raised_here_and_the_workers_answer_again():
    with ChunkWorkers(range(6), 2) as workers:
        with pytest.raises(RuntimeError, match="ValueError: three is not allowed"):
            workers.map(_fails_on_three)
        assert [v for v, _ in workers.map(_times, 1)] == list(range(6))  # the pipes stayed in step


def test_a_worker_that_dies_is_an_error_naming_its_exit_code():
    with ChunkWorkers(range(4), 2) as workers, pytest.raises(RuntimeError, match="exit code 7"):
        workers.map(_dies)


class _Counter:
    """An item whose state changes where it is held."""

    def __init__(self, n: int) -> None:
        self.n, self.calls = n, 0


def _count(item: _Counter, factor: int) -> tuple[int, int]:
    item.calls += 1
    return item.n * factor, item.calls


def _pid(item: object) -> int:
    return os.getpid()


def test_dask_chunks_map_in_order_on_every_worker_and_keep_their_state(dask_client):
    with DaskChunks([_Counter(i) for i in range(5)], dask_client) as workers:
        assert workers.jobs == 2
        first, second = workers.map(_count, 3), workers.map(_count, 10)
        pids = set(workers.map(_pid))
    assert first == [(3 * i, 1) for i in range(5)]
    assert second == [(10 * i, 2) for i in range(5)]  # the same items, changed by the first map
    assert len(pids) == 2 and os.getpid() not in pids


def test_dask_chunks_raise_a_failing_item_here_and_answer_again(dask_client):
    with DaskChunks(list(range(6)), dask_client) as workers:
        with pytest.raises(RuntimeError, match="on Dask failed: ValueError: three is not allowed"):
            workers.map(_fails_on_three)
        assert [v for v, _ in workers.map(_times, 1)] == list(range(6))
    with DaskChunks([7], dask_client) as one:  # fewer items than workers: one chunk
        assert one.jobs == 1 and one.map(_times, 2)[0][0] == 14
