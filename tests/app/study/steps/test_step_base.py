"""What a step kind's code is given: the context's refusals name the step, a scenario is a shipped one."""

from __future__ import annotations

import pytest

from app.study.errors import NotCurrent
from app.study.progress import Progress
from app.study.protocol import load_protocol
from app.study.steps.base import StepContext, StepProblem, check_scenario
from app.study.steps.debrief import DebriefStep
from app.study.steps.device import DeviceStep


def _context(step: int) -> StepContext:
    progress = Progress(secret="5a" * 16, session_id="s", step=step, trial=0)
    return StepContext(None, load_protocol("demo"), progress, None, lambda: 0.0)  # type: ignore[arg-type]


def test_the_current_step_of_a_kind_or_a_refusal_naming_the_kind_and_the_step():
    demo = load_protocol("demo")
    device_at = next(i for i, s in enumerate(demo.steps) if s.kind == "device")
    ctx = _context(device_at)
    assert ctx.current(DeviceStep) == demo.steps[device_at]
    assert ctx.at(device_at, DeviceStep) == demo.steps[device_at]
    with pytest.raises(NotCurrent, match="the participant is not at a debrief step"):
        ctx.current(DebriefStep)
    with pytest.raises(NotCurrent, match=f"step {device_at + 1} is not the current step"):
        ctx.at(device_at + 1, DeviceStep)
    with pytest.raises(NotCurrent, match="not at a device step"):
        _context(len(demo.steps)).current(DeviceStep)  # past the last step


def test_a_scenario_is_a_shipped_ones_name_never_a_path():
    check_scenario("human-study")
    for name in ("atlantis", "../../etc/passwd", "sim/scenarios/lab-1.json"):
        with pytest.raises(StepProblem, match="unknown scenario") as info:
            check_scenario(name)
        assert info.value.field == "scenario"
