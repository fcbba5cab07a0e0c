"""The observer scene's lane labels: a long one (a fitted robot's) is cut to fit over its world."""

from __future__ import annotations

from app.live.scene import LABEL_CHARS, short_label


def test_a_long_lane_label_is_cut_and_a_short_one_kept():
    assert short_label("frontier") == "frontier"
    long = "adaptive-switch (fitted to PROLIFIC-RESULTS-002, job dabc0935)"
    cut = short_label(long)
    assert len(cut) <= LABEL_CHARS and cut.endswith("…") and long.startswith(cut[:-1])
