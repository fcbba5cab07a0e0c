"""What the benchmarks report: the public calls a user makes, and no stale reasons."""

from __future__ import annotations

import inspect

import benchmarks.bench_passive as bench_passive
import benchmarks.bench_sim as bench_sim


def test_posterior_headline_is_the_public_call():
    post = bench_sim.posterior_costs(1, n=200, ve_queries=1)
    assert set(post) == {"posterior_us", "table_index_us", "pgmpy_ve_us"}
    assert post["posterior_us"] > 0 and post["table_index_us"] > 0
    src = inspect.getsource(bench_sim.main)
    assert 'post["pgmpy_ve_us"] / post["posterior_us"]' in src


def test_stop_mode_reason_is_the_one_irsim_2_12_has():
    doc = bench_sim.__doc__
    assert "skips its sensor updates" not in doc
    assert "freezes the robot" in doc


def test_scaling_sizes_are_interleaved_within_each_repeat():
    src = inspect.getsource(bench_sim.main)
    loop = src[src.index("for _ in range(args.repeats):  # every size") :]
    assert loop.index("for kind, size, sc in worlds:") < loop.index("time_steps(sc, c, short)")


def test_categorical_nb_shown_with_and_without_validation():
    car = bench_passive.car_benchmark(1)
    assert {"CategoricalNB", "CategoricalNB compute"} <= set(car["single_row_us"])
    assert "sched_setaffinity" in inspect.getsource(bench_passive.main)
