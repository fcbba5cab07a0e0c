"""strategies.softmax_money: the money IRL's recovery agent acting in the simulator (its choice model is
tested with the fit, in tests/strategies/fit/test_money.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.episode import Episode
from sim.log import MemoryLog, parse_rows
from sim.runner import run_episode
from sim.scenario import load_scenario
from strategies.params import params_to_dict
from strategies.registry import make_strategy
from strategies.softmax_money import SoftmaxMoneyParams


@pytest.mark.parametrize("known_map", [True, False])
def test_it_carries_out_its_choices_within_the_budget(known_map):
    """Each classified target got exactly the k features chosen for it, J never exceeds R, and it finds
    its way round the walls with the map and without it (then from its depth rays)."""
    agent = make_strategy("softmax-money", params={"omega_B": 30.0, "omega_D": 0.3, "omega_J": 1.0})
    log = MemoryLog()
    run_episode(Episode(load_scenario("human-study"), "money", 5, known_map=known_map), agent, log=log)
    episode = parse_rows(log.rows)
    assert episode.end["reason"] == "all_classified"
    assert max(row["J"] for row in episode.steps) <= 30
    reads: dict[str, int] = {}
    for row in episode.steps:
        test, outcome = row["test"], row["outcome"]
        if test and outcome["accepted"] and test["kind"] == "observe":
            reads[test["target"]] = reads.get(test["target"], 0) + 1
    chosen = {target: k for _, target, k in agent.choices_made}
    assert len(chosen) == 30 and {t: reads.get(t, 0) for t in chosen} == chosen
    assert sum(chosen.values()) == episode.steps[-1]["J"]


def test_params_round_trip_through_the_registry():
    params = SoftmaxMoneyParams(omega_B=12.0, omega_D=0.7, omega_J=3.0, temperature=2.0)
    agent = make_strategy("softmax-money", params=params_to_dict(params))
    assert agent.params == params_to_dict(params)
    assert params.beta == (6.0, 0.35, 1.5)
    with pytest.raises(ValueError, match="speed_frac"):
        make_strategy("softmax-money", params={"speed_frac": 0.0})


@pytest.mark.parametrize("start", [(0.21, 0.21, 225.0), (0.21, 2.0, 135.0)], ids=["corner", "wall"])
def test_it_gets_off_a_wall_it_starts_pressed_against(start):
    """Pressed into a corner (or against a wall, facing into it) under fog, with nothing detected: its
    centre is inside the walls' inflation, so no cell is reachable to explore to. It used to leave along
    the longest depth ray, into the corner: pinned there with v = 0.45 m/s for the whole run
    (577 of 600 s in contact). It must get clear of the walls within a few seconds."""
    from tests.sim.conftest import make_scenario

    scenario = make_scenario(width=6.0, height=4.0, targets=((5.5, 3.5),), obstacles=[], start=start)
    log = MemoryLog()
    run_episode(Episode(scenario, "fog", 0), make_strategy("softmax-money"), log=log, max_steps=300)
    steps = parse_rows(log.rows).steps
    first_free = next(i for i, row in enumerate(steps) if not row["contact"])
    assert first_free <= 40  # 4 s: turn away, drive off
    assert sum(row["contact"] for row in steps) <= 45
    assert max(math.dist(row["pose"][:2], start[:2]) for row in steps) > 1.5


# The episodes the conformance test once excused (its seeds: 11 + the condition's
# index in its list). Going to a target — a false alarm next to a wall in lab-3, a target behind a long
# wall on webots-b — it was pinned against the wall on 79-97 % of 200 s.
PINNED = [
    ("lab-3", "time", 12),
    ("lab-3", "money", 13),
    ("lab-3", "time+money+fog", 15),
    ("webots-b-13", "none", 11),
    ("webots-b-15", "none", 11),
    ("webots-b-7", "time", 12),
]


@pytest.mark.parametrize(("scenario", "condition", "seed"), PINNED, ids=[f"{s}-{c}" for s, c, _ in PINNED])
def test_going_to_a_target_it_does_not_stay_pressed_against_a_wall(scenario, condition, seed):
    from testkit.stuck import stuck_report

    log = MemoryLog()
    run_episode(
        Episode(load_scenario(scenario), condition, seed),
        make_strategy("softmax-money"),
        log=log,
        max_steps=2000,
    )
    assert stuck_report(log.rows).problems() == []


def test_the_grid_blocks_exactly_the_cells_within_the_inflation_of_a_point():
    """It used to block every cell within inflation + half a cell of the point's cell centre (lab-3's
    0.78 m passage closed to a 0.3 m robot)."""
    from strategies.softmax_money import _Grid

    grid = _Grid(0.0, 0.0, 4.0, 4.0, 0.2, 0.25)
    point = np.array([[2.03, 1.97]])
    grid.block_points(point)
    near = np.hypot(*(grid.centres - point[0]).T) <= 0.25
    assert np.array_equal(grid.blocked, near) and near.sum() == 4


def test_a_straight_escape_must_not_cross_what_was_hit():
    """Pressed against a wall (its centre one radius off it), the body may leave away from the wall but
    not through it."""
    from strategies.softmax_money import _Grid

    grid = _Grid(0.0, 0.0, 4.0, 4.0, 0.2, 0.3)
    wall = np.column_stack([np.full(81, 2.0), np.linspace(0.0, 4.0, 81)])  # x = 2 m, seen by the rays
    grid.block_points(wall)
    here = np.array([1.8, 2.0])  # touching the wall (radius 0.2 m)
    assert grid.line_clear(here, np.array([1.0, 2.3]), 0.15)
    assert not grid.line_clear(here, np.array([2.6, 2.0]), 0.15)
    assert not grid.line_clear(here, np.array([1.0, 2.0]), 0.25)  # the body is already nearer than that
