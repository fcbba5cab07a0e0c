"""strategies.softmax_money: the money IRL's recovery agent acting in the simulator (its choice model is
tested with the fit, in tests/strategies/fit/test_money.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.episode import Episode
from sim.log import MemoryLog, parse_rows
from sim.runner import run_episode
from sim.scenario import load_scenario, parse_scenario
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


def _block_points_numpy(grid, points):
    """`_Grid.block_points`'s blocking as it was written in numpy before it was compiled (the reference)."""
    r = math.ceil(grid.inflate / grid.cell) + 1
    dx, dy = (d.ravel() for d in np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1)))
    ix = np.floor((points[:, 0] - grid.x0) / grid.cell).astype(int)[:, None] + dx[None, :]
    iy = np.floor((points[:, 1] - grid.y0) / grid.cell).astype(int)[:, None] + dy[None, :]
    cx = (ix + 0.5) * grid.cell + grid.x0 - points[:, 0:1]
    cy = (iy + 0.5) * grid.cell + grid.y0 - points[:, 1:2]
    ok = (ix >= 0) & (ix < grid.nx) & (iy >= 0) & (iy < grid.ny) & (cx * cx + cy * cy <= grid.inflate**2)
    blocked = np.zeros_like(grid.blocked)
    blocked[iy[ok] * grid.nx + ix[ok]] = True
    return blocked


@pytest.mark.parametrize("inflate_m", [0.25, 0.3, 0.45])
def test_the_compiled_blocking_blocks_what_the_numpy_form_blocks(inflate_m):
    from strategies.softmax_money import _Grid

    rng = np.random.default_rng(5)
    grid = _Grid(-1.3, 2.1, 6.0, 5.0, 0.2, inflate_m)
    # inside, on the edges and beyond the grid (those block only what lies on it); on cell boundaries too
    points = np.concatenate(
        [rng.uniform((-2.5, 1.0), (6.0, 8.5), size=(300, 2)), [[-1.3, 2.1], [4.7, 7.1], [-1.1, 2.3]]]
    )
    grid.block_points(points)
    assert np.array_equal(grid.blocked, _block_points_numpy(grid, points))
    assert 0 < grid.blocked.sum() < grid.blocked.size
    marked = _Grid(-1.3, 2.1, 6.0, 5.0, 0.2, inflate_m)
    marked._mark_hits(points)  # the numpy marking, which the known map's edges still use
    assert np.array_equal(grid.hit, marked.hit) and grid.hit.any()
    tight = _Grid(-1.3, 2.1, 6.0, 5.0, 0.2, inflate_m, tight_m=0.2)  # the margin-free grid beside it
    tight.block_points(points)
    assert np.array_equal(tight.blocked, grid.blocked)
    assert np.array_equal(tight.tight, _block_points_numpy(_Grid(-1.3, 2.1, 6.0, 5.0, 0.2, 0.2), points))


def _line_clear_numpy(grid, p, q, radius_m):
    """`_Grid.line_clear` as it was written in numpy before it was compiled (the reference)."""
    from sim.geometry import point_segment_distance

    f = grid.fine_m
    lo = (np.minimum(p, q) - radius_m - (grid.x0, grid.y0)) / f
    hi = (np.maximum(p, q) + radius_m - (grid.x0, grid.y0)) / f
    x0, y0 = max(0, int(lo[0])), max(0, int(lo[1]))
    x1, y1 = min(grid.hit.shape[1], int(hi[0]) + 1), min(grid.hit.shape[0], int(hi[1]) + 1)
    jy, jx = np.nonzero(grid.hit[y0:y1, x0:x1])
    if len(jx) == 0:
        return True
    pts = np.column_stack([(jx + x0 + 0.5) * f + grid.x0, (jy + y0 + 0.5) * f + grid.y0])
    return bool(point_segment_distance(pts, p[None, :], q[None, :]).min() >= radius_m)


def test_the_compiled_line_test_answers_as_the_numpy_form():
    from strategies.softmax_money import _Grid

    rng = np.random.default_rng(9)
    grid = _Grid(-0.7, 0.3, 6.0, 6.0, 0.2, 0.3)
    grid.block_points(rng.uniform(-0.7, 6.3, size=(120, 2)))
    answers = []
    for _ in range(3000):
        p, q = rng.uniform(-1.0, 7.0, size=(2, 2))
        q = p if rng.random() < 0.02 else q  # a zero-length move too
        radius = float(rng.choice([0.15, 0.25, 0.3]))
        got = grid.line_clear(p, q, radius)
        answers.append(got)
        assert got == _line_clear_numpy(grid, p, q, radius), (p, q, radius)
    assert 0.1 < np.mean(answers) < 0.9  # both answers are common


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


@pytest.mark.parametrize("seed", [0, 1])
def test_it_leaves_a_pocket_its_margin_closes(seed):
    """Started inside a ring of walls whose four doors are 0.6 m wide: wider than the body (0.4 m), but the
    grid's margin closes them. It turned there for the whole episode (71.6 full turns in 300 s; first seen
    in a corridor world's room, between a box and two walls); now it leaves on the grid without the margin
    and classifies the four targets outside. Squeezing through a door at the body's radius grazes it."""
    from sim.generate import obstacles_from, scenario_dict, wall
    from testkit.stuck import stuck_report

    lo, hi = 3.2, 4.8
    pieces = []
    for x0, y0, x1, y1 in [(lo, lo, hi, lo), (lo, hi, hi, hi), (lo, lo, lo, hi), (hi, lo, hi, hi)]:
        pieces += wall(x0, y0, x1, y1, doors=[((hi - lo) / 2, 0.6)])
    targets = [(1.0, 1.0), (7.0, 7.0), (1.0, 7.0), (7.0, 1.0)]
    data = scenario_dict(
        "ring", "A ring of walls, 0.6 m doors.", 8.0, 8.0, obstacles_from(pieces), targets, (4, 4, 0)
    )
    log = MemoryLog()
    run_episode(
        Episode(parse_scenario(data, "ring"), "none", seed),
        make_strategy("softmax-money"),
        log=log,
        max_steps=3000,
    )
    report = stuck_report(log.rows)
    assert report.classified == 4 and report.most_turns_in_place < 3 and report.longest_no_progress_s < 60
