"""The stuck detector on hand-made logs: each check fires on the motion it names and not on its neighbours
(driving on, one scan turn, moving about in a small disc slowly, anything once every target is
classified)."""

from __future__ import annotations

import math

from testkit.stuck import LIVELOCK_PATH_M, LIVELOCK_S, SPIN_TURNS, stuck_report

DT_S = 0.1
RADIUS_M = 0.2  # still radius 1 m, spin radius 0.2 m


def _log(poses, *, visible=None, n_targets=2):
    """A header and one step row per (x, y, theta); `visible(k)` gives the ids seen at step k."""
    rows = [
        {
            "type": "header",
            "targets": [{"id": f"t{i}"} for i in range(n_targets)],
            "start_pose": list(poses[0]),
            "body": {"radius_m": RADIUS_M},
        }
    ]
    for k, (x, y, theta) in enumerate(poses):
        rows.append(
            {
                "type": "step",
                "k": k,
                "t_s": round((k + 1) * DT_S, 6),
                "pose": [x, y, theta],
                "contact": False,
                "visible": visible(k) if visible else [],
                "outcome": None,
                "test": None,
            }
        )
    return rows


def _orbit(seconds, radius_m, speed_mps, centre=(5.0, 5.0)):
    """Driving round a circle: moving, never getting anywhere."""
    w = speed_mps / radius_m
    return [
        (
            centre[0] + radius_m * math.cos(w * k * DT_S),
            centre[1] + radius_m * math.sin(w * k * DT_S),
            w * k * DT_S + math.pi / 2,
        )
        for k in range(round(seconds / DT_S))
    ]


def _turn_in_place(seconds, rate_radps, at=(5.0, 5.0)):
    return [(at[0], at[1], rate_radps * k * DT_S) for k in range(round(seconds / DT_S))]


def test_orbiting_a_spot_for_minutes_is_a_livelock_even_when_targets_come_into_view():
    # 0.27 m/s round a 0.4 m circle for 200 s; a new target glimpsed every 40 s excuses no-progress, not this
    poses = _orbit(200.0, 0.4, 0.27)
    rows = _log(poses, visible=lambda k: [f"t{k // 400}"] if k % 400 == 0 else [], n_targets=6)
    report = stuck_report(rows)
    assert report.longest_no_progress_s < 60.0  # the old check is excused by the sightings …
    problems = report.problems()
    assert any(p.startswith("livelock") for p in problems), problems  # … the new one is not
    assert report.longest_livelock_s >= LIVELOCK_S and report.livelock_path_m >= LIVELOCK_PATH_M
    # planners are not exempt from it
    assert any(p.startswith("livelock") for p in report.problems(idle_by_design=True))


def test_moving_about_slowly_in_a_small_disc_is_no_livelock_and_driving_on_is_neither():
    slow = _orbit(200.0, 0.4, 0.04)  # 8 m in 200 s: below the path that makes it a livelock
    assert not any(p.startswith("livelock") for p in stuck_report(_log(slow)).problems())
    straight = [(1.0 + 0.3 * k * DT_S, 1.0, 0.0) for k in range(2000)]
    report = stuck_report(_log(straight))
    assert report.problems() == [] and report.longest_livelock_s == 0.0 and report.most_turns_in_place == 0.0


def test_turning_in_place_more_than_the_limit_is_spinning_and_one_scan_is_not():
    scan = _turn_in_place(2 * math.pi / 1.0 + 0.05, 1.0)  # one full turn at 1 rad/s
    report = stuck_report(_log(scan))
    assert 0.95 < report.most_turns_in_place <= 1.05
    assert report.problems(idle_by_design=True) == []
    spinning = _turn_in_place(60.0, 1.0)  # 9.5 turns
    report = stuck_report(_log(spinning))
    assert report.most_turns_in_place > SPIN_TURNS
    assert any(p.startswith("spinning") for p in report.problems(idle_by_design=True))
    # a turn the other way counts as much: the heading's unwrapped change is summed in absolute value
    back_and_forth = [(5.0, 5.0, math.sin(k * DT_S) * 3.0) for k in range(600)]
    assert stuck_report(_log(back_and_forth)).most_turns_in_place > SPIN_TURNS


def test_spinning_with_every_target_classified_is_not_reported():
    spinning = _turn_in_place(60.0, 1.0)
    rows = _log(spinning, n_targets=1)
    rows[2] |= {
        "test": {"kind": "classify", "target": "t0"},
        "outcome": {"accepted": True},
    }
    report = stuck_report(rows)
    assert report.classified == 1 and report.problems(idle_by_design=True) == []
