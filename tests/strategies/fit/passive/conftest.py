"""What the tests of strategies.fit.passive share: the default cue table as a pair model, its tables (a
fixture: computed once per module), and a passive log of generated trials and answers."""

from __future__ import annotations

import pytest

from sim.passive_log import PassiveLog, PassiveTrialRecord, passive_header
from strategies.fit.passive.model import FitTables, PairModel
from strategies.stimuli import DEFAULT_CUES

MODEL = PairModel(tuple(c.name for c in DEFAULT_CUES), tuple(c.validity for c in DEFAULT_CUES))
CUE_ROWS = [{"name": c.name, "values": list(c.values), "validity": c.validity} for c in DEFAULT_CUES]


@pytest.fixture(scope="module")
def tables():
    return FitTables.of(MODEL)


def passive_log(
    trials, answers, *, participant="p1", deadline_ms=None, timed_out=(), interrupted=(), prior=0.5
) -> PassiveLog:
    recs = []
    for i, (t, a) in enumerate(zip(trials, answers, strict=True)):
        miss = i in timed_out or i in interrupted
        recs.append(
            PassiveTrialRecord(
                id=f"t{i}",
                phase=t.phase,
                block=t.block,
                trial=t.trial,
                left_cues=t.left,
                right_cues=t.right,
                correct_side=t.correct_side,
                response=None if miss else a,
                rt_ms=None,
                deadline_ms=t.deadline_ms if deadline_ms is None else deadline_ms,
                timed_out=i in timed_out,
                feedback=t.feedback,
                interrupted=i in interrupted,
            )
        )
    header = passive_header(CUE_ROWS, participant=participant, prior=prior)
    return PassiveLog(header=header, trials=tuple(recs), source=f"{participant}.jsonl")
