from collections import Counter
from datetime import timedelta

import pytest

from app.store import Store
from app.study.protocol import load_protocol
from app.study.runner import NotCurrent, Refused, StudyClosed, StudyRunner

GOOD_DEVICE = {"renderer": "ANGLE (NVIDIA)", "width_px": 1280, "height_px": 800, "fps": 60.0, "key": " "}


@pytest.fixture
def runner(tmp_path):
    store = Store(f"sqlite:///{tmp_path / 's.sqlite3'}")
    protocol = load_protocol("paper")
    store.create_study(protocol.name, protocol.to_document(), study_id="paper")
    yield StudyRunner(store)
    store.close()


def test_groups_are_balanced_across_participants(runner):
    groups = [runner.enter("paper", f"p{i}", True)[0].group for i in range(7)]
    assert Counter(groups) == {"none": 3, "moderate": 2, "intense": 2}
    assert groups[:3] == ["none", "moderate", "intense"]


def test_entering_needs_consent_and_an_open_study(runner):
    with pytest.raises(ValueError, match="consent"):
        runner.enter("paper", "p", False)
    with pytest.raises(StudyClosed, match="no study"):
        runner.enter("nope", "p", True)
    runner._store.set_study_open("paper", False)
    with pytest.raises(StudyClosed, match="closed"):
        runner.enter("paper", "p", True)


def test_a_token_reaches_its_participant_only(runner):
    a, token_a = runner.enter("paper", "a", True)
    b, token_b = runner.enter("paper", "b", True)
    assert runner.participant_for_token(token_a).id == a.id
    assert runner.participant_for_token(token_b).id == b.id
    assert runner.participant_for_token(token_a + "x") is None and runner.participant_for_token("") is None
    assert len(token_a) >= 43  # 256 random bits


def test_the_passive_test_deadline_is_the_groups_and_the_stimuli_are_the_participants_own(runner):
    a, _ = runner.enter("paper", "a", True)  # none: 2000 ms
    b, _ = runner.enter("paper", "b", True)  # moderate: 750 ms
    for p in (a, b):
        runner.device(p, 1, GOOD_DEVICE)
        runner.advance(p, 2)
    assert runner.next_passive(a)["deadline_ms"] == 2000  # training: fixed 2 s for everyone
    first_a, first_b = runner.next_passive(a), runner.next_passive(b)
    assert (first_a["left"], first_a["right"]) != (first_b["left"], first_b["right"]) or first_a[
        "id"
    ] != first_b["id"]
    with pytest.raises(NotCurrent):
        runner.advance(a, 2)  # a double click on the instructions page is not a second step
    with pytest.raises(NotCurrent):
        runner.active_trial(a)


def test_the_balance_counts_finished_and_recently_active_participants_not_abandoned_or_excluded(
    runner, monkeypatch
):
    import app.store.people as store_module  # update_participant stamps last_seen_at there

    now = store_module.utcnow
    store = runner._store
    long_ago = now() - timedelta(seconds=runner.protocol("paper").assignment_timeout_s + 60)

    def last_seen_long_ago(p) -> None:
        monkeypatch.setattr(store_module, "utcnow", lambda: long_ago)
        store.update_participant(p.id, progress=store.get_participant(p.id).progress)
        monkeypatch.setattr(store_module, "utcnow", now)

    def enter(pid: str) -> object:
        return runner.enter("paper", pid, True)[0]

    p1, p2, p3 = enter("p1"), enter("p2"), enter("p3")
    assert [p.group for p in (p1, p2, p3)] == ["none", "moderate", "intense"]
    last_seen_long_ago(p1)  # abandoned: nothing stored for longer than the timeout
    p4 = enter("p4")
    p5 = enter("p5")
    assert (p4.group, p5.group) == ("none", "none")  # p1 no longer counts
    store.exclude_participant(p4.id, by="Dr. A", reason="attention check")
    store.exclude_participant(p5.id, by="Dr. A", reason="attention check")
    assert enter("p6").group == "none"  # neither do excluded ones
    store.update_participant(p2.id, finished=True)
    last_seen_long_ago(p2)  # finished long ago: still counts
    last_seen_long_ago(p3)  # abandoned
    assert [enter("p7").group, enter("p8").group] == ["intense", "none"]


def test_a_recruitment_id_that_finished_is_refused_and_one_that_did_not_is_resumed(runner):
    first, token = runner.enter("paper", "SONA-5", True)
    again, token_again = runner.enter("paper", "SONA-5", True)
    assert again.id == first.id and token_again != token
    assert (
        runner.participant_for_token(token) is None
        and runner.participant_for_token(token_again).id == first.id
    )
    runner._store.update_participant(first.id, finished=True)
    with pytest.raises(Refused, match="already completed"):
        runner.enter("paper", "SONA-5", True)
    assert len(runner._store.list_participants("paper")) == 1
    # without a recruitment id every entry is a participant of its own
    assert runner.enter("paper", None, True)[0].id != runner.enter("paper", None, True)[0].id
