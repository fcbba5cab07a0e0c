"""An optional start region: each episode draws its start pose from its own seed, in a fourth stream."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from sim.episode import Episode
from sim.interface import Action
from sim.log import header_row
from sim.scenario import ScenarioError, load_scenario, parse_scenario, scenario_json
from tests.sim.conftest import scenario_data

BOX = [[3.0, 0.5], [3.5, 0.5], [3.5, 1.5], [3.0, 1.5]]


def with_region(region, **kw):
    data = scenario_data(targets=((2.0, 1.0), (5.0, 3.0)), obstacles=[BOX], **kw)
    data["agent"]["start_region"] = region
    return data


def run(sc, seed, steps=60):
    ep = Episode(sc, "none", seed)
    ep.reset()
    poses = [ep.start_pose]
    for k in range(steps):
        poses.append(ep.step(Action(0.4, 0.5 if (k // 15) % 2 else -0.5)).pose)
    return ep, poses


def test_the_start_is_drawn_from_the_seed_inside_the_region_and_clear():
    sc = parse_scenario(with_region({"box_m": [0.5, 0.5, 5.5, 3.5], "theta_deg": [0, 90]}), "r.json")
    starts = {}
    for seed in range(20):
        ep = Episode(sc, "none", seed)
        ep.reset()
        x, y, th = ep.start_pose
        assert 0.5 <= x <= 5.5 and 0.5 <= y <= 3.5 and 0.0 <= th <= math.pi / 2
        assert sc.start_region.clear_points(sc.workspace, sc.agent.radius_m, np.array([[x, y]]))[0]
        assert header_row(ep, "x")["start_pose"] == list(ep.start_pose)
        starts[seed] = ep.start_pose
        again = Episode(sc, "none", seed)
        again.reset()
        assert again.start_pose == ep.start_pose  # same seed, same start
    assert len(set(starts.values())) == 20  # deterministic strategies no longer repeat one path


def test_the_other_streams_draw_as_before():
    # the world (classes, features) and the recognition noise do not depend on the region
    plain = load_scenario("lab-1")
    data = scenario_json(plain)
    data["agent"]["start_region"] = {"box_m": [0.2, 0.2, 0.6, 1.6]}
    region = parse_scenario(data, "lab-1-region")
    for seed in (0, 3, 11):
        a, b = Episode(plain, "fog", seed), Episode(region, "fog", seed)
        a.reset()
        b.reset()
        assert a.start_pose == plain.start_pose
        assert [(t.class_index, t.feature_indices) for t in a.truth] == [
            (t.class_index, t.feature_indices) for t in b.truth
        ]
        # the odometry stream is the one the three-way split gave before the start stream existed
        old_odometry = np.random.Generator(np.random.PCG64(np.random.SeedSequence(seed).spawn(3)[1]))
        assert a._odometry_rng.bit_generator.state == old_odometry.bit_generator.state
        assert b._odometry_rng.bit_generator.state == old_odometry.bit_generator.state


def test_without_a_region_nothing_changes():
    # same seeds, same results: the fixed start and the world of a shipped scenario, and its hash
    sc = load_scenario("webots-a-15")
    assert sc.start_region is None and "start_region" not in scenario_json(sc)["agent"]
    _, p1 = run(sc, 5)
    _, p2 = run(sc, 5)
    assert p1 == p2 and p1[0] == sc.start_pose


def test_region_round_trips_and_enters_the_hash():
    data = with_region({"polygon_m": [[0.5, 0.5], [2.5, 0.5], [1.5, 3.0]], "theta_deg": [-45, 45]})
    sc = parse_scenario(data, "r.json")
    again = parse_scenario(scenario_json(sc), "again")
    assert again.start_region == sc.start_region and again.content_hash == sc.content_hash
    plain = copy.deepcopy(data)
    del plain["agent"]["start_region"]
    assert parse_scenario(plain, "p").content_hash != sc.content_hash


@pytest.mark.parametrize(
    ("region", "match"),
    [
        (
            {"box_m": [0.5, 0.5, 7.0, 3.0]},
            r"agent\.start_region\.box_m: vertex \(7\.0, 0\.5\) of 'start_region' is outside",
        ),
        (
            {"box_m": [3.05, 0.6, 3.45, 1.4]},
            r"agent\.start_region\.box_m: no admissible start in 10000 random tries",
        ),
        ({"box_m": [2, 2, 1, 3]}, r"agent\.start_region\.box_m: must be \[x_min, y_min, x_max, y_max\]"),
        (
            {"box_m": [0, 0, 1, 1], "polygon_m": [[0, 0], [1, 0], [0, 1]]},
            r"agent\.start_region: needs exactly one of box_m",
        ),
        (
            {"polygon_m": [[0, 0], [1, 1], [1, 0], [0, 1]]},
            r"agent\.start_region\.polygon_m: region 'start_region' is self-intersecting",
        ),
        (
            {"box_m": [0.5, 0.5, 2, 2], "theta_deg": [90, 0]},
            r"agent\.start_region\.theta_deg: must be \[min, max\]",
        ),
        ({"box_m": [0.5, 0.5, 2, 2], "size": 1}, r"agent\.start_region: unknown field\(s\) \['size'\]"),
    ],
)
def test_bad_regions_are_refused_naming_the_field(region, match):
    with pytest.raises(ScenarioError, match=r"^r\.json: " + match):
        parse_scenario(with_region(region), "r.json")


def test_a_drawn_start_is_never_in_contact():
    """Starts were drawn clear by the radius alone, so some began inside the contact margin: in contact at
    step 0 (a corridor world, seed 1 of `bench_stuck --random-start`: a planner stayed so for 600 s)."""
    from sim.generate import generate_corridor_rooms
    from sim.scenario import with_random_start

    sc = with_random_start(parse_scenario(generate_corridor_rooms(1, 16), "corridor"))
    in_contact = []
    for seed in range(300):
        ep = Episode(sc, "none", seed)
        if ep.reset().contact:
            in_contact.append((seed, ep.start_pose))
    assert in_contact == []
