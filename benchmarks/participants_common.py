"""What the two participant benchmarks share (`bench_participants.py`: headless participants under load;
`bench_key_latency.py`: key-to-frame latency in Chromium): the experimenter token of their servers, the
camera messages that move a participant's view, and the viser frame decoder (the test suite's probe)."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from tests.app.viser_probe import decode_frame  # noqa: E402

__all__ = ["ADMIN_TOKEN", "CAMERA_TYPES", "decode_frame"]

ADMIN_TOKEN = "bench-token-" + "x" * 20
CAMERA_TYPES = ("SetCameraPositionMessage", "SetCameraLookAtMessage")
