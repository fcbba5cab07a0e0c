"""Step `device`: is this browser fit for the 3D hunt?

    {"kind": "device", "title": "...", "text": "...", "policy": "refuse" | "warn" | "allow",
     "min_width_px": 800, "min_height_px": 600, "min_fps": 20, "software_webgl": "problem" | "fine"}

The page (static/js/steps/device.js) measures the browser (WebGL renderer, window size, a key press, the
frame rate) and sends `POST .../device {step, renderer, vendor, width_px, height_px, fps, key, touch}`. What
fails the step's thresholds is a problem (the server reads "software or not" from the renderer itself),
and `policy` says what a problem does: `refuse` keeps the participant on the step (they may fix it and
check again), `warn` shows it and lets them go on, `allow` only records it. Every check is stored with
the participant, stamped by the server. The answer: the verdict (`pass`, `warn`, `allow`: moved on;
`refuse`: still at the step), the problems found, and the view after it.
"""

from __future__ import annotations

import re
from typing import Any, Literal

from pydantic import Field

from app.study.steps.base import Action, Handled, In, Out, StepContext, StepKind, StepModel, ViewOut

# renderers that draw without a GPU (WEBGL_debug_renderer_info's UNMASKED_RENDERER_WEBGL)
SOFTWARE_RENDERER = re.compile(
    r"swiftshader|llvmpipe|softpipe|software|basic render|offscreen", re.IGNORECASE
)


class DeviceStep(StepModel):
    kind: Literal["device"]
    title: str = "Your device"
    text: str = (
        "A quick check that this browser can show the 3D hunt: it reads your graphics renderer and window "
        "size and measures the frame rate for about a second. Then press the space bar."
    )
    policy: Literal["refuse", "warn", "allow"] = "warn"
    min_width_px: int = Field(default=800, ge=0, le=10_000)
    min_height_px: int = Field(default=600, ge=0, le=10_000)
    min_fps: float = Field(default=20.0, ge=0, le=240)
    software_webgl: Literal["problem", "fine"] = "problem"  # a renderer without a GPU (SwiftShader, llvmpipe)


class DeviceIn(In):
    step: int = Field(ge=0)
    renderer: str | None = Field(default=None, max_length=300)
    vendor: str | None = Field(default=None, max_length=300)
    width_px: int = Field(ge=0, le=100_000)
    height_px: int = Field(ge=0, le=100_000)
    fps: float = Field(ge=0, le=1000)
    key: str | None = Field(default=None, max_length=32)
    touch: bool = False


class DeviceView(ViewOut):
    kind: Literal["device"]
    title: str
    text: str
    policy: Literal["refuse", "warn", "allow"]
    min_width_px: int
    min_height_px: int
    min_fps: float


class DeviceVerdict(Out):
    verdict: Literal["pass", "warn", "allow", "refuse"]  # refuse: still at the step
    problems: list[str]


def view(_: StepContext, step: DeviceStep) -> dict[str, Any]:
    return {
        "kind": "device",
        "title": step.title,
        "text": step.text,
        "policy": step.policy,
        "min_width_px": step.min_width_px,
        "min_height_px": step.min_height_px,
        "min_fps": step.min_fps,
    }


def problems_of(step: DeviceStep, report: DeviceIn) -> tuple[bool, list[str]]:
    """Whether the renderer draws without a GPU, and what fails the step's thresholds."""
    renderer = report.renderer or ""
    software = not renderer or bool(SOFTWARE_RENDERER.search(renderer))
    problems = []
    if not report.key:
        problems.append("no key press reached the page")
    if software and step.software_webgl == "problem":
        # plain words for the participant; the renderer string itself is kept in the stored report
        problems.append(
            "this browser draws the 3D view without a graphics card, so the hunt may stutter: if you can, "
            "turn on hardware acceleration in the browser's settings or use another browser"
            if renderer
            else "this browser cannot draw the 3D view (WebGL is off or missing): if you can, turn it on "
            "or use another browser"
        )
    if report.width_px < step.min_width_px or report.height_px < step.min_height_px:
        problems.append(
            f"the window is {report.width_px}×{report.height_px} px; the study needs at least "
            f"{step.min_width_px}×{step.min_height_px}"
        )
    if report.fps < step.min_fps:
        problems.append(
            f"the page draws {report.fps:.0f} frames a second; the study needs {step.min_fps:.0f}"
        )
    return software, problems


def check(ctx: StepContext, report: DeviceIn) -> Handled:
    """Judge and store the device report; move on unless the verdict is `refuse`."""
    step = ctx.at(report.step, DeviceStep)
    software, problems = problems_of(step, report)
    verdict = "pass" if not problems else step.policy
    ctx.store.add_participant_event(
        ctx.participant.id,
        "device",
        report.model_dump(exclude={"step"})
        | {"software": software, "problems": problems, "verdict": verdict},
        step=report.step,
    )
    moved_on = ctx.progress.next_step() if verdict != "refuse" else None
    return Handled(moved_on, {"verdict": verdict, "problems": problems})


KIND = StepKind(
    DeviceStep,
    view,
    DeviceView,
    actions=(
        Action(
            "device",
            check,
            body=DeviceIn,
            response=DeviceVerdict,
            with_view=True,
            summary="the device check's report",
        ),
    ),
)
