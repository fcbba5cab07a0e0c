"""The key-latency measurement of bench_key_latency.py and bench_participants.py (testkit/key_latency.py):
the latency matching and the camera-move detection (no timing asserted)."""

from __future__ import annotations

import msgpack
import zstandard

from testkit.key_latency import camera_changes, latencies_ms, report_keys


def _frame(messages: list[dict]) -> bytes:
    """A server -> client viser frame (testkit/viser_probe/wire.py: the layout), no binary buffers."""
    inner = msgpack.packb({"messages": messages, "timestampSec": 0.0, "binaryBufferLengths": []})
    packed = zstandard.ZstdCompressor(level=1).compress(inner)
    return len(inner).to_bytes(8, "little") + len(packed).to_bytes(8, "little") + packed


def test_latency_is_to_the_first_move_after_each_key_down():
    moves_s = [10.000, 10.020, 11.030, 11.050]
    assert latencies_ms([9_990.0, 11_000.0, 12_000.0], moves_s) == [
        (10.000 * 1e3) - 9_990.0,
        (11.030 * 1e3) - 11_000.0,
    ]


def test_a_camera_move_is_a_value_unlike_the_last_one():
    last: dict = {}
    look = {"type": "SetCameraLookAtMessage", "look_at": [1.0, 0.0, 1.6], "initial": False}
    pos = {"type": "SetCameraPositionMessage", "position": [0.0, 0.0, 1.6], "initial": False}
    assert not camera_changes(_frame([pos, look]), last)  # the first values: nothing to compare with
    assert not camera_changes(_frame([pos, look]), last)  # re-asserted: no move
    assert not camera_changes(
        _frame([{"type": "SetPositionMessage", "name": "/x", "position": [5, 5, 5]}]), last
    )
    assert camera_changes(_frame([pos, {**look, "look_at": [0.9, 0.1, 1.6]}]), last)


def test_the_report_has_a_line_per_view_mode_and_none_without_presses():
    assert report_keys([]) == []
    k = {
        "view": "hidden", "p50_ms": 12.0, "p95_ms": 20.0, "max_ms": 31.0, "presses": 4, "hunts": 1,
        "unmatched_presses": 0, "keydown_to_handler_p50_ms": 1.0, "keydown_to_handler_p95_ms": 2.0,
        "handler_to_frame_p50_ms": 11.0, "handler_to_frame_p95_ms": 18.0, "event_delivery_p50_ms": 0.5,
        "event_delivery_max_ms": 3.0, "loadavg_1min": 1.5,
    }  # fmt: skip
    lines = report_keys([k])
    assert len(lines) == 2 and lines[0].startswith("keys: Chromium")
    assert lines[1].startswith("  view hidden: p50 12.0 ms, p95 20.0 ms, max 31.0, over 4 presses")
