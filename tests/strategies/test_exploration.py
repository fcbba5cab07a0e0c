import math

import numpy as np
import pytest

from sim.episode import Episode
from sim.interface import Action
from sim.log import MemoryLog, parse_rows
from sim.metrics import metrics_from_log
from sim.runner import run_episode
from strategies.exploration import (
    AreaCoverage,
    Depth,
    ForwardMotion,
    RandomWalk,
    ReplayDepth,
    WallFollow,
    WallFollowParams,
)
from strategies.registry import make_strategy
from tests.sim.conftest import make_scenario

ROOM = dict(width=8.0, height=6.0, targets=((7.5, 5.5),), obstacles=[])


def drive(explorer_factory, steps, condition="none", **world):
    world = {**ROOM, **world}
    ep = Episode(make_scenario(**world), condition, 0)
    obs = ep.reset()
    explorer = explorer_factory(ep.task)
    explorer.restart(obs)
    poses = []
    for _ in range(steps):
        v, w = explorer.motion(obs)
        assert math.isfinite(v) and math.isfinite(w)
        r = ep.step(Action(v, w))
        poses.append(r.pose)
        obs = r.observation
    return ep, np.array(poses)


def test_depth_views_split_the_fan():
    ahead = Episode(make_scenario(**ROOM, start=(4.0, 3.0, 0.0)), "none", 0)
    assert Depth(ahead.task).front_m(ahead.reset()) == pytest.approx(4.0, abs=0.01)  # the east wall 4 m ahead
    ep = Episode(make_scenario(**ROOM, start=(4.0, 5.5, 0.0)), "none", 0)
    obs = ep.reset()
    d = Depth(ep.task)
    assert d.front_m(obs) == pytest.approx(0.5 / math.sin(math.radians(15)), rel=0.02)  # the ±15° rays
    side = d.side_m(obs, "left")
    assert side is not None and side == pytest.approx(0.5, abs=0.01)  # the north wall 0.5 m to the left
    far = Episode(make_scenario(**ROOM, start=(1.0, 3.0, 180.0)), "fog", 0)
    assert Depth(far.task).side_m(far.reset(), "right") is None  # fog: nothing within 1 m on the right


def test_replay_depth_reads_every_observation_as_depth_does():
    # a fog walk: sides seen and not seen (None), contact with walls, all of it read once up front
    ep = Episode(make_scenario(**ROOM, start=(1.0, 3.0, 180.0)), "fog", 0)
    explorer = WallFollow(ep.task)
    observations = [ep.reset()]
    explorer.restart(observations[0])
    for _ in range(400):
        observations.append(ep.step(Action(*explorer.motion(observations[-1]))).observation)
    plain, replay = Depth(ep.task), ReplayDepth(ep.task, observations)
    for side in ("left", "right"):
        got = [replay.side_m(o, side) for o in observations]
        assert got == [plain.side_m(o, side) for o in observations]
        assert None in got and any(v is not None for v in got)
    assert [replay.front_m(o) for o in observations] == [plain.front_m(o) for o in observations]
    assert [replay.nearest_m(o) for o in observations] == [plain.nearest_m(o) for o in observations]
    other = Episode(make_scenario(**ROOM, start=(4.0, 3.0, 0.0)), "none", 0).reset()  # not among them: read
    assert replay.front_m(other) == plain.front_m(other) == pytest.approx(4.0, abs=0.01)
    assert ReplayDepth(ep.task, []).front_m(other) == plain.front_m(other)


def test_wall_follow_keeps_its_distance_along_a_wall():
    # Start beside the south wall heading east: the wall is on the right.
    _ep, poses = drive(
        lambda t: WallFollow(t, WallFollowParams(side="right", wall_distance_m=0.45)),
        120,
        condition="fog",
        start=(1.0, 0.5, 0.0),
    )
    along = poses[40:100]
    assert along[:, 0].max() - along[:, 0].min() > 2.0  # it travels along the wall
    assert np.all(np.abs(along[:, 1] - 0.45) < 0.15)  # at about the set distance


def test_wall_follow_goes_round_the_room():
    _ep, poses = drive(lambda t: WallFollow(t), 1500, condition="fog", start=(1.0, 0.5, 0.0))
    # It reaches all four walls' neighbourhoods.
    assert poses[:, 0].min() < 1.0 and poses[:, 0].max() > 7.0
    assert poses[:, 1].min() < 1.0 and poses[:, 1].max() > 5.0


PILLAR = [[(3.8, 2.8), (4.2, 2.8), (4.2, 3.2), (3.8, 3.2)]]  # a 0.4 m column in the middle of the room


@pytest.mark.parametrize("condition", ["none", "fog"])
def test_wall_follow_leaves_a_pillar_it_has_gone_round(condition):
    # Start with the pillar ahead on the right: the follower takes it as its wall and goes round it, and
    # the old one did so for ever (176 collisions in every seed), 0.45 m from its centre.
    # Once round, it must leave it for the rest of the room, and not come back to circle it.
    _ep, poses = drive(
        lambda t: WallFollow(t),
        900,
        condition=condition,
        obstacles=PILLAR,
        start=(3.0, 3.5, 0.0),
    )
    from_pillar = np.hypot(poses[:, 0] - 4.0, poses[:, 1] - 3.0)
    assert from_pillar[50:100].max() < 0.7  # seconds 5-10: round the pillar
    assert from_pillar[200:].min() > 1.5  # after 20 s: gone, along the room's walls


def test_wall_follow_does_not_circle_at_a_wall_far_off():
    # Clear S_P sees the south wall 2.5 m off on the right; the old follower steered at it at the full
    # turn rate and drove a 0.27 m circle for ever. It must get somewhere instead.
    _ep, poses = drive(lambda t: WallFollow(t), 300, condition="none", start=(4.0, 3.0, 0.0))
    assert np.hypot(poses[-1, 0] - 4.0, poses[-1, 1] - 3.0) > 1.5 or np.ptp(poses[:, 0]) > 3.0


def test_wall_follow_goes_round_a_room_with_a_pillar_without_leaving_the_walls_early():
    # Inside a room the net turn toward the wall stays under a full turn: the island rule must not fire.
    _ep, poses = drive(
        lambda t: WallFollow(t), 1500, condition="fog", start=(1.0, 0.5, 0.0), obstacles=PILLAR
    )
    assert poses[:, 0].min() < 1.0 and poses[:, 0].max() > 7.0
    assert poses[:, 1].min() < 1.0 and poses[:, 1].max() > 5.0


def test_wall_follow_params_are_checked():
    with pytest.raises(ValueError, match="follow_range_m"):
        WallFollowParams(follow_range_m=0.0)
    with pytest.raises(ValueError, match="leave_after_turns"):
        WallFollowParams(leave_after_turns=float("nan"))


def test_area_coverage_sweeps_parallel_lanes():
    _ep, poses = drive(lambda t: AreaCoverage(t), 2500, condition="fog", start=(0.5, 0.5, 0.0))
    cells = {(int(x), int(y)) for x, y, _ in poses}
    assert len(cells) >= 0.7 * 8 * 6  # most 1 m cells of the room are crossed
    assert poses[:, 0].max() > 7.0 and poses[:, 1].max() > 5.0


def test_area_coverage_escapes_a_dead_end():
    # A 1.2 m wide dead-end corridor along y: lanes along x are blocked at once.
    walls = [
        [(0.0, 2.0), (3.0, 2.0), (3.0, 2.1), (0.0, 2.1)],
        [(0.0, 3.3), (3.0, 3.3), (3.0, 3.4), (0.0, 3.4)],
    ]
    _ep, poses = drive(
        lambda t: AreaCoverage(t), 1500, condition="fog", start=(0.5, 2.7, 90.0), obstacles=walls
    )
    assert poses[:, 0].max() > 4.0  # it leaves the corridor


def test_random_walk_and_forward_are_seeded():
    def run(factory, seed):
        return drive(lambda t: factory(t, rng=np.random.default_rng(seed)), 300)[1]

    for factory in (lambda t, rng: RandomWalk(t, rng=rng), lambda t, rng: ForwardMotion(t, rng=rng)):
        a, b, c = run(factory, 1), run(factory, 1), run(factory, 2)
        assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_forward_explore_mostly_drives_forward():
    hall = dict(width=20.0, height=20.0, start=(10.0, 10.0, 0.0))
    _ep, poses = drive(lambda t: ForwardMotion(t, rng=np.random.default_rng(0)), 600, **hall)
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    assert np.mean(steps > 0.03) > 0.6  # mostly moving at speed


@pytest.mark.parametrize("name", ["wall-follow", "area-coverage", "random-walk", "forward-explore"])
def test_standalone_strategies_find_and_classify_targets(name):
    sc = make_scenario(width=8.0, height=6.0, targets=((2.5, 1.0), (6.0, 4.5), (4.0, 3.0)), obstacles=[])
    log = MemoryLog()
    run_episode(Episode(sc, "none", 1), make_strategy(name), log=log)
    m = metrics_from_log(parse_rows(log.rows))
    assert m.N_v >= 1 and m.J >= 1
    modes = {r["mode"] for r in log.rows[1:-1]}
    assert "interact" in modes


def test_area_coverage_does_not_retrace_a_lane_when_the_next_one_is_blocked():
    # Sweeping north along the west wall, the first shift (to the left, west) is blocked at once.
    _ep, poses = drive(lambda t: AreaCoverage(t), 2000, condition="fog", start=(0.45, 0.5, 90.0))
    assert poses[:, 0].max() > 6.0  # it moves on across the room instead of driving the same lane
