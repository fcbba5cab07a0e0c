"""strategies.motion: the corridor ahead against numpy, the steering law, pure pursuit, backing off, the stall
watch and the wander."""

import math

import numpy as np
import pytest

from sim.episode import Episode
from sim.geometry import wrap_angle
from strategies.motion import (
    Backoff,
    Corridor,
    Drive,
    Progress,
    Wander,
    front_gap,
    heading_error,
    next_waypoint,
)
from tests.sim.conftest import make_scenario

DRIVE = dict(speed_mps=1.0, turn_rate_radps=1.5, turn_gain=2.5, turn_in_place_rad=0.8)


def drive(**kw) -> Drive:
    return Drive(**{**DRIVE, "stop_gap_m": 0.05, "slow_gap_m": 0.5, **kw})


def numpy_front_gap(depth, angles, max_range, reach):
    """The disc of radius `reach` driven straight ahead: the first hit point it touches (brute force)."""
    hit = depth < max_range - 1e-6
    px, py = depth * np.cos(angles), depth * np.sin(angles)
    inside = hit & (px > 0) & (np.abs(py) < reach)
    if not inside.any():
        return math.inf
    return float(np.min(px[inside] - np.sqrt(reach**2 - py[inside] ** 2)))


@pytest.mark.parametrize("seed", range(5))
def test_the_compiled_corridor_is_the_brute_force_one(seed):
    rng = np.random.default_rng(seed)
    angles = np.linspace(-math.pi / 4, math.pi / 4, 91)
    depth = rng.uniform(0.05, 5.0, size=91)
    depth[rng.random(91) < 0.3] = 5.0  # no hit at the sensor's range
    got = front_gap(depth, np.cos(angles), np.sin(angles), 5.0, 0.22)
    assert got == pytest.approx(numpy_front_gap(depth, angles, 5.0, 0.22), rel=1e-12)
    # The side of a ray does not matter: the planners once passed |sin|.
    assert front_gap(depth, np.cos(angles), np.abs(np.sin(angles)), 5.0, 0.22) == got


def test_a_corridor_reads_a_wall_ahead_from_the_episode_rays():
    # A wall whose face is 2 m ahead: the body (radius r) can drive 2 m − r − 2 cm before it touches the face.
    sc = make_scenario(obstacles=(((3.0, 0.5), (3.2, 0.5), (3.2, 3.5), (3.0, 3.5)),), start=(1.0, 2.0, 0.0))
    ep = Episode(sc, "none", 0)
    obs = ep.reset()
    corridor = Corridor(ep.task)
    reach = ep.task.agent.radius_m + 0.02
    angles = np.asarray(ep.task.depth_angles_rad)
    assert corridor.free_m(obs.depth_m) == pytest.approx(
        numpy_front_gap(obs.depth_m, angles, ep.task.passive.radius_m, reach), rel=1e-12
    )
    assert 2.0 - reach - 0.01 < corridor.free_m(obs.depth_m) < 2.0 - reach + 0.01
    under_fog = Episode(make_scenario(start=(3.0, 2.0, 0.0)), "fog", 0)
    assert Corridor(under_fog.task).free_m(under_fog.reset().depth_m) == math.inf  # nothing within reach


def test_the_stop_gap_shuts_the_way_at_or_below_it_and_the_frontier_agents_rule_only_below():
    inclusive, strict = drive(), drive(shut_at_stop_gap=False)
    assert inclusive.shut(0.05) and not strict.shut(0.05)
    assert inclusive.shut(0.049) and strict.shut(0.049)
    assert not inclusive.shut(0.051) and not strict.shut(0.051)
    # At exactly the stop gap both drive at speed 0: only whether the way counts as blocked differs.
    assert inclusive.steer(0.0, 0.05) == strict.steer(0.0, 0.05) == (0.0, 0.0)
    assert inclusive.blocked(0.3, 0.05) and not strict.blocked(0.3, 0.05)
    assert not inclusive.blocked(0.9, 0.0)  # beyond turn_in_place_rad it turns, it does not drive into it


def test_the_steering_law_turns_in_place_then_drives_slower_as_the_corridor_closes():
    d = drive()
    v, w = d.steer(1.0, math.inf)  # beyond turn_in_place_rad: turn on the spot, ω clipped
    assert v == 0.0 and w == 1.5
    assert d.steer(-1.0, math.inf) == (0.0, -1.5)
    v, w = d.steer(0.2, math.inf)
    assert v == pytest.approx(math.cos(0.2) ** 2) and w == pytest.approx(0.5)
    assert d.steer(0.0, 0.5)[0] == 1.0 and d.steer(0.0, 10.0)[0] == 1.0
    assert d.steer(0.0, 0.275)[0] == pytest.approx(0.5)  # half way from the stop gap to the slow gap
    assert d.steer(0.0, 0.01) == (0.0, 0.0)
    assert d.turn(0.1) == pytest.approx(0.25) and d.turn(5.0) == 1.5


def test_heading_error_is_the_wrapped_bearing_from_the_pose():
    assert heading_error((0.0, 0.0, 0.0), 1.0, 1.0) == pytest.approx(math.pi / 4)
    assert heading_error((1.0, 1.0, math.pi), 0.0, 1.0) == 0.0
    e = heading_error((0.0, 0.0, 3.0), math.cos(-3.0), math.sin(-3.0))  # the short way: through π
    assert e == pytest.approx(2 * math.pi - 6.0) and -math.pi <= e < math.pi


def test_pure_pursuit_skips_waypoints_within_the_lookahead_and_stops_at_the_last():
    path = [(0.0, 0.0), (0.1, 0.0), (0.2, 0.0), (0.5, 0.0), (1.0, 0.0)]
    assert next_waypoint(path, 0, 0.0, 0.0, 0.3) == 3
    assert next_waypoint(path, 4, 0.0, 0.0, 0.3) == 4  # never goes back
    assert next_waypoint(path, 3, 1.0, 0.0, 0.3) == 3  # the current one is out of reach: keep it
    assert next_waypoint(path, 3, 0.9, 0.0, 0.5) == 4  # the rest within reach: the last
    assert next_waypoint([], 0, 0.0, 0.0, 0.3) == 0


def test_backing_off_lasts_its_steps_and_can_be_cancelled():
    b = Backoff(3, 0.3)
    assert not b.step()
    assert b.start() == -0.3  # this step backs off …
    assert [b.step() for _ in range(3)] == [True, True, False]  # … and two more
    b.start()
    b.cancel()
    assert not b.step()


def test_a_stall_is_reported_once_per_window_and_the_watch_starts_again():
    p = Progress(10, 0.1)
    assert not p.stalled(0.0, 0.0, 9)  # not due yet
    assert p.stalled(0.05, 0.0, 10)  # 0.05 m in 10 steps
    assert not p.stalled(0.05, 0.0, 15)  # the window started again at step 10
    assert not p.stalled(0.5, 0.0, 20)  # moved 0.45 m
    p.restart(0.5, 0.0, 100)
    assert not p.stalled(0.5, 0.0, 105) and p.stalled(0.5, 0.0, 110)
    assert Progress(10, 0.1, k=-(10**9)).stalled(0.0, 0.0, 0)  # a watch started long ago is due at once


def test_wander_draws_its_headings_from_the_seed_and_a_new_one_when_blocked_ahead():
    draws = np.random.default_rng(7).uniform(-math.pi, math.pi, size=3)
    w = Wander(np.random.default_rng(7), turn_away_gap_m=0.15)
    e = w.error(0.0, math.inf, False)
    assert w.heading_rad == float(draws[0]) and e == wrap_angle(draws[0])
    w.error(float(draws[0]), 1.0, False)  # facing it, the way clear: keep it
    assert w.heading_rad == float(draws[0])
    e = w.error(float(draws[0]), 0.1, False)  # facing it, the way shut: a new one, steered for next step
    assert e == 0.0 and w.heading_rad == float(draws[1])
    w.error(float(draws[1]), 1.0, True)  # touching something
    assert w.heading_rad == float(draws[2])
    w.restart()
    assert w.heading_rad is None
    w.error(0.0, 1.0, False)
    assert w.heading_rad is not None and w.heading_rad != float(draws[2])


def test_a_blocked_wanderer_turns_to_where_its_body_fits_not_to_a_slit():
    """Drawn blind, a new heading in a doorway was nearly always blocked again: the robot turned from one
    to the next on the spot. Now it is drawn among the rays along which the body fits for 1 m: no ray's
    end point lies in the body-wide corridor ahead."""
    from strategies.motion import Wander

    angles = np.linspace(-math.pi / 4, math.pi / 4, 100)
    depth = np.full(100, 0.8)  # a wall 0.8 m off
    depth[55:] = 5.0  # an opening to the left, to the fan's edge
    depth[20] = 5.0  # a slit: one ray sees far, its neighbours do not
    corner = math.asin(0.2 / 0.8)  # a ray ending 0.8 m off at this angle touches the body's corridor
    for seed in range(20):
        wander = Wander(np.random.default_rng(seed), 0.15, body_radius_m=0.2)
        wander.heading_rad = 0.0  # facing the wall, blocked: a new heading is drawn
        wander.error(0.0, 0.05, False, depth, angles)
        assert angles[54] + corner - 1e-9 <= wander.heading_rad <= angles[99] + 1e-9
    # with no way for the body among the rays, the draw is over every heading, as before
    wander = Wander(np.random.default_rng(0), 0.15, body_radius_m=0.2)
    wander.heading_rad = 0.0
    wander.error(0.0, 0.05, False, np.full(100, 0.8), angles)
    assert wander.heading_rad == np.random.default_rng(0).uniform(-math.pi, math.pi)
