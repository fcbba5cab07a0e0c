"""A participant who classifies every object they have seen, from where they stand: refused with a message,
nothing stored; the same participant walks up to an object and classifies it: accepted. Reveals likewise."""

from __future__ import annotations

import math

import pytest

from app.live.participants import REFUSALS, Hunt
from app.store import Store
from app.study.steps.active import ActiveTrialSpec


@pytest.fixture
def store(tmp_path):
    with Store(f"sqlite:///{tmp_path / 's.sqlite3'}") as s:
        yield s


@pytest.fixture
def hunt(store):
    session = store.create_session("participant", "visit", meta={})
    spec = ActiveTrialSpec("p1", session, 0, 0, 0, "human-study", "none", 60.0, 12345, "the hunt")
    h = Hunt(spec, store)
    h.start_clock("view_ready")  # the clock runs: keys, reveals and classifications count
    yield h
    h.stop()


def walk_into_reach(hunt: Hunt, target_id: str) -> None:
    """Keys toward the target until it is within reach (test-side truth: the page has none)."""
    goal = next(t for t in hunt.episode.scenario.targets if t.id == target_id)
    for _ in range(400):
        if any(v.id == target_id for v in hunt.obs.in_active()):
            return
        x, y, theta = hunt.pose
        error = math.atan2(goal.y_m - y, goal.x_m - x) - theta
        error = math.atan2(math.sin(error), math.cos(error))
        hunt.press(0, 1 if error > 0 else -1) if abs(error) > 0.1 else hunt.press(1, 0)
        hunt.step()
    raise AssertionError(f"never reached {target_id}")


def test_classifying_an_object_seen_from_afar_is_refused_and_nothing_is_stored(hunt, store):
    far = [v for v in hunt.obs.visible if not v.in_active]
    assert far and max(v.range_m for v in far) > 5.0  # objects seen from metres away, none in reach
    for v in far:
        label = hunt.labels.label(v.id)  # the label drawn on it in the participant's view
        hunt.classify(label, "treasure")
        assert hunt.message == REFUSALS["not_in_active_view"] and "closer" in hunt.message
        assert hunt.hud()["message"] == hunt.message
        hunt.reveal(label)
        assert hunt.message == REFUSALS["not_in_active_view"]
    for _ in range(3):
        hunt.step()
    assert not hunt.obs.classified and not hunt.obs.revealed and hunt.obs.spent == 0
    hunt.stop()
    (log,) = store.episode_logs(hunt.spec.session_id)
    assert len(log.steps) == 3 and all(s["test"] is None and s["outcome"] is None for s in log.steps)


def test_an_unknown_label_or_class_is_refused(hunt):
    hunt.classify("ZZ", "treasure")
    assert hunt.message == "That object is not in view."
    with pytest.raises(ValueError, match="class must be one of"):
        hunt.classify(hunt.labels.label(hunt.obs.visible[0].id), "gold")


def test_an_object_walked_up_to_is_revealed_and_classified(hunt):
    near = min(hunt.obs.visible, key=lambda v: v.range_m)
    label = hunt.labels.label(near.id)
    walk_into_reach(hunt, near.id)
    hunt.press(0, 0)
    hunt.reveal(label)
    hunt.step()
    assert hunt.obs.spent == 1 and len(hunt.obs.revealed[near.id]) == 1
    hunt.classify(label, "treasure")
    hunt.step()
    assert hunt.obs.classified == {near.id: "treasure"} and hunt.message == "Classified as treasure."
