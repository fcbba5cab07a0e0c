"""Step `active_training`: an item cannot be passed before it has been shown for its features' and class's
times, counted from when it became current on the server."""

from __future__ import annotations

import pytest

from app.study.errors import NotCurrent, TooEarly
from app.study.progress import Progress
from app.study.protocol import load_protocol
from app.study.steps.active_training import ActiveTrainingStep, advance, items
from app.study.steps.base import StepContext


def _context(now_ms: float, since_ms: float | None) -> tuple[StepContext, ActiveTrainingStep]:
    demo = load_protocol("demo")
    i = next(i for i, s in enumerate(demo.steps) if isinstance(s, ActiveTrainingStep))
    progress = Progress(secret="5a" * 16, session_id="s", step=i, trial=1)
    if since_ms is not None:
        progress = progress.replace(at=(i, 1, since_ms))
    return StepContext(None, demo, progress, None, lambda: now_ms), demo.steps[i]  # type: ignore[arg-type]


def test_an_item_passed_before_its_time_names_the_wait_and_one_shown_long_enough_moves_on():
    ctx, step = _context(now_ms=1000.0, since_ms=0.0)  # the demo: 3 features × 600 ms + 1000 ms = 2800 ms
    with pytest.raises(TooEarly, match="is shown for 2800 ms: advance in 1800 ms") as info:
        advance(ctx, step, 1)
    assert info.value.wait_ms == 1800
    ctx, step = _context(now_ms=2800.0, since_ms=0.0)
    assert (advance(ctx, step, 1).step, advance(ctx, step, 1).trial) == (ctx.progress.step, 2)
    with pytest.raises(NotCurrent, match="item 0 is not the current item"):
        advance(ctx, step, 0)


def test_an_item_whose_start_the_record_does_not_know_is_timed_from_now():
    ctx, step = _context(now_ms=5000.0, since_ms=None)
    with pytest.raises(TooEarly, match="advance in 2800 ms"):
        advance(ctx, step, 1)


def test_the_items_are_the_participants_own_and_show_no_more_than_features_and_class():
    ctx, step = _context(now_ms=0.0, since_ms=None)
    drawn = items(ctx, step)
    assert drawn == items(ctx, step) and len(drawn) == step.trials
    assert all(set(item) == {"features", "class"} for item in drawn)
    other = ctx.progress.replace(secret="a5" * 16)
    assert items(StepContext(None, ctx.protocol, other, None, ctx.now_ms), step) != drawn  # type: ignore[arg-type]
