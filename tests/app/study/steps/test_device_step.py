"""Step `device`: what fails the step's thresholds is a problem; the server reads the renderer itself."""

from __future__ import annotations

from app.study.steps.device import DeviceIn, DeviceStep, problems_of

STEP = DeviceStep(kind="device", min_width_px=800, min_height_px=600, min_fps=20)
GOOD = {
    "step": 1,
    "renderer": "ANGLE (NVIDIA GeForce)",
    "width_px": 1280,
    "height_px": 800,
    "fps": 60.0,
    "key": " ",
}


def test_a_laptop_with_a_gpu_has_no_problem():
    assert problems_of(STEP, DeviceIn(**GOOD)) == (False, [])


def test_each_threshold_names_what_failed():
    software, problems = problems_of(
        STEP, DeviceIn(**GOOD | {"renderer": "Google SwiftShader", "width_px": 640, "fps": 9.6, "key": None})
    )
    assert software
    assert problems == [
        "no key press reached the page",
        "this browser draws the 3D view without a graphics card, so the hunt may stutter: if you can, "
        "turn on hardware acceleration in the browser's settings or use another browser",
        "the window is 640×800 px; the study needs at least 800×600",
        "the page draws 10 frames a second; the study needs 20",
    ]


def test_no_renderer_counts_as_software_and_a_step_may_accept_software_webgl():
    software, problems = problems_of(STEP, DeviceIn(**GOOD | {"renderer": None}))
    assert software and problems == [
        "this browser cannot draw the 3D view (WebGL is off or missing): if you can, turn it on or use "
        "another browser"
    ]
    fine = STEP.model_copy(update={"software_webgl": "fine"})
    assert problems_of(fine, DeviceIn(**GOOD | {"renderer": "llvmpipe (LLVM 15)"})) == (True, [])
