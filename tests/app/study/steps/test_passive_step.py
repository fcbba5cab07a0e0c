"""Step `passive`: the server's clock against the page's RT, feedback in training only, blocks numbered
across the protocol's passive steps."""

from __future__ import annotations

from types import SimpleNamespace

from app.study.progress import Progress
from app.study.protocol import load_protocol
from app.study.steps.base import StepContext
from app.study.steps.passive import PassiveStep, block_base, draw, feedback, record, rt_flag
from sim.passive_log import PassiveTrialRecord


def test_an_rt_that_does_not_fit_the_servers_interval_is_flagged():
    assert rt_flag(480.0, 520.0, allowance_ms=250) is None
    assert rt_flag(600.0, 520.0, allowance_ms=250) == "rt_above_server_interval"  # longer than the server saw
    assert (
        rt_flag(100.0, 520.0, allowance_ms=250) == "rt_below_server_interval"
    )  # more than the network's share
    assert rt_flag(None, 520.0, allowance_ms=250) is None and rt_flag(100.0, None, allowance_ms=250) is None


def _trial(response: str | None, with_feedback: bool) -> PassiveTrialRecord:
    return PassiveTrialRecord(
        id="t", phase="training", block=0, trial=0, left_cues=(0, 1), right_cues=(1, 1), correct_side="left",
        response=response, rt_ms=None, deadline_ms=2000, timed_out=response is None, feedback=with_feedback,
    )  # fmt: skip


def test_feedback_is_given_in_training_only():
    assert feedback(_trial("left", True)) == {"correct": True}
    assert feedback(_trial("right", True)) == {"correct": False}
    assert feedback(_trial("left", False)) == {"correct": None}  # a test block says nothing
    assert feedback(_trial(None, True)) == {"correct": None}


def test_blocks_are_numbered_across_the_protocols_passive_steps_and_each_trial_is_its_keys():
    paper = load_protocol("paper")
    passive = [i for i, s in enumerate(paper.steps) if isinstance(s, PassiveStep)]
    training, test = passive
    progress = Progress(secret="5a" * 16, session_id="s", step=test, trial=130)
    participant = SimpleNamespace(group="moderate")  # a test block's deadline is the group's
    ctx = StepContext(participant, paper, progress, None, lambda: 0.0)  # type: ignore[arg-type]
    assert block_base(ctx, training) == 0 and block_base(ctx, test) == 1
    key, trial = draw(ctx, paper.steps[test])
    again_key, again = draw(ctx, paper.steps[test])
    assert (key, trial) == (again_key, again)  # the participant's own trial, drawn again the same
    issued = ctx.progress.replace(issued=ctx.progress.trial_id())
    answered = StepContext(participant, paper, issued, None, lambda: 0.0)  # type: ignore[arg-type]
    row = record(answered, paper.steps[test], trial, "left", 400.0, False)
    assert (row.phase, row.block, row.trial, row.id) == ("test", 1 + 2 - 1, 10, f"s.{test}.130.0")
    assert row.deadline_ms == 750 and not row.feedback
