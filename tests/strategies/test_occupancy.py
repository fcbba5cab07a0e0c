"""The occupancy grid of frontier exploration: rays marked free and occupied, inflation, frontier cells, the
nearest frontier by path cost."""

import math

import numpy as np
import pytest

from sim.episode import Episode
from strategies.frontier import FrontierExplore
from strategies.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyGrid
from tests.sim.conftest import make_scenario


def test_grid_marks_free_cells_along_rays_and_the_hit_cell_occupied():
    # A wall whose face is at x = 3.0, 2 m ahead of the agent, in a clear 6 m × 4 m room.
    sc = make_scenario(obstacles=(((3.0, 0.5), (3.2, 0.5), (3.2, 3.5), (3.0, 3.5)),), start=(1.0, 2.0, 0.0))
    ep = Episode(sc, "none", 0)
    obs = ep.reset()
    strategy = FrontierExplore()
    strategy.reset(task=ep.task, seed=0)
    strategy.act(obs)
    grid = strategy.grid_
    s = grid.state

    def at(x, y):
        return s[grid.cell_of(x, y)]

    assert obs.depth_m[len(obs.depth_m) // 2] == pytest.approx(2.0, abs=1e-3)  # the ray nearest 0°
    assert [at(x, 2.05) for x in (1.05, 1.55, 2.05, 2.55, 2.95)] == [FREE] * 5
    assert at(3.05, 2.05) == OCCUPIED  # the cell the wall's face lies in (the face is on a cell edge)
    assert at(3.15, 2.05) == UNKNOWN and at(4.0, 2.05) == UNKNOWN  # behind the wall
    assert at(0.5, 2.05) == UNKNOWN  # behind the agent: outside the 90° sensor
    assert at(1.0, 2.15) == FREE  # under the body
    occupied = grid.centre_of(np.flatnonzero(s == OCCUPIED))
    # Every occupied cell holds a wall surface: the wall's face, or the room's boundary walls.
    on_face = (np.abs(occupied[:, 0] - 3.05) < 1e-9) & (occupied[:, 1] > 0.5) & (occupied[:, 1] < 3.5)
    # The room's walls at y = 0 and y = 4 lie on cell edges too: their hits go to the cells beyond.
    on_boundary = (np.abs(occupied[:, 1] + 0.05) < 1e-9) | (np.abs(occupied[:, 1] - 4.05) < 1e-9)
    assert (on_face | on_boundary).all()
    assert on_face.sum() == 30  # the whole face, y from 0.5 to 3.5, is inside the fan
    lethal, margin = grid.inflation()  # the incremental stamps agree with scipy's dilation
    assert np.array_equal(grid.lethal, lethal) and np.array_equal(grid.margin, margin)
    # Lethal: within the body radius plus half a cell (0.25 m) of an occupied cell's centre; the margin
    # adds the clearance (0.35 m).
    assert grid.lethal[grid.cell_of(2.85, 2.05)] and not grid.lethal[grid.cell_of(2.75, 2.05)]
    assert grid.margin[grid.cell_of(2.75, 2.05)] and not grid.margin[grid.cell_of(2.65, 2.05)]


def test_a_ray_at_maximum_range_marks_no_hit():
    # Under fog S_P is 1 m: nothing is within reach in the open room, so nothing is occupied.
    sc = make_scenario(start=(3.0, 2.0, 0.0))
    ep = Episode(sc, "fog", 0)
    obs = ep.reset()
    assert np.all(obs.depth_m == ep.task.passive.radius_m)
    strategy = FrontierExplore()
    strategy.reset(task=ep.task, seed=0)
    strategy.act(obs)
    grid = strategy.grid_
    s = grid.state
    assert not np.any(s == OCCUPIED) and not grid.margin.any()
    # The grid is in the odometry frame: the start is (0, 0), heading 0.
    assert s[grid.cell_of(0.95, 0.05)] == FREE and s[grid.cell_of(1.05, 0.05)] == UNKNOWN
    assert (
        s[grid.cell_of(0.65, 0.65)] == FREE and s[grid.cell_of(0.85, 0.85)] == UNKNOWN
    )  # the 45° ray ends in the cell at (0.75, 0.75)


def corridor_grid():
    """A hand-made map: a free corridor (rows 20–39, columns 10–49) between two walls, open at both
    ends into unknown space. The agent is at column 22, 1.2 m from the west end and 2.7 m from the east."""
    grid = OccupancyGrid(cell_m=0.1, side_m=6.0, body_radius_m=0.2, clearance_m=0.1)
    states = np.full((grid.n, grid.n), UNKNOWN, dtype=np.int8)
    states[20:40, 10:50] = FREE
    states[19, 9:51] = OCCUPIED
    states[40, 9:51] = OCCUPIED
    return grid, states


def xy(grid, row, col):
    return tuple(grid.centre_of(row * grid.n + col))


def test_frontier_cells_are_free_clear_of_walls_and_touch_unknown():
    grid, states = corridor_grid()
    grid.set_states(states)
    mask = grid.frontier_mask()
    expected = np.zeros_like(mask)
    # The margin (3.5 cells from a wall's cells) excludes rows 20–22 and 37–39.
    expected[23:37, 10] = expected[23:37, 49] = True
    assert np.array_equal(mask, expected)
    # In the margin band but outside the lethal zone (2.5 cells): rows 22 and 37, the fallback goals.
    expected[[22, 37], 10] = expected[[22, 37], 49] = True
    loose = grid.frontier_mask(margin_too=True)
    assert np.array_equal(loose, expected)
    assert all(grid.is_goal(int(c)) == bool(loose.ravel()[c]) for c in range(grid.n * grid.n))
    grid.ban(*xy(grid, 30, 49), 0.35)
    assert not grid.frontier_mask()[27:34, 49].any() and grid.frontier_mask()[23:27, 49].all()


def test_the_nearest_frontier_is_chosen_by_path_not_by_straight_line():
    grid, states = corridor_grid()
    grid.set_states(states)
    start = xy(grid, 30, 22)
    kwargs = dict(min_goal_m=1.0, margin_cost=8.0, lethal_cost=500.0)
    goal, path, length_m = grid.nearest_frontier(*start, **kwargs)
    assert goal % grid.n == 10  # open corridor: the west end, 1.2 m away
    assert length_m == pytest.approx(1.2)
    assert tuple(path[0]) == pytest.approx(start) and tuple(path[-1]) == pytest.approx(xy(grid, 30, 10))
    assert np.all(np.abs(np.diff(path, axis=0)).max(axis=1) <= 0.1 + 1e-9)  # 8-neighbour steps
    # A wall across the west part with a gap narrower than the body: east is now nearer by path.
    states[20:37, 16] = OCCUPIED
    grid.set_states(states)
    goal, path, length_m = grid.nearest_frontier(*start, **kwargs)
    assert goal % grid.n == 49 and 2.7 <= length_m < 3.0
    cells = [grid.cell_of(x, y) for x, y in path]
    assert not grid.lethal[cells].any()
    # With the east end banned, the west one is still reachable, through the gap at lethal cost.
    grid.ban(*xy(grid, 30, 49), 1.0)
    goal, path, _ = grid.nearest_frontier(*start, **kwargs)
    assert goal % grid.n == 10


def test_goals_nearer_than_min_goal_are_taken_only_when_nothing_farther_is_left():
    grid, states = corridor_grid()
    grid.set_states(states)
    kwargs = dict(margin_cost=8.0, lethal_cost=500.0)
    goal, _, _ = grid.nearest_frontier(*xy(grid, 30, 12), min_goal_m=1.0, **kwargs)
    assert goal % grid.n == 49  # the west end is 0.2 m away
    goal, _, _ = grid.nearest_frontier(*xy(grid, 30, 12), min_goal_m=10.0, **kwargs)
    assert goal % grid.n == 10
    states[19:41, 9] = states[19:41, 50] = OCCUPIED  # both ends closed: nothing unknown is reachable
    grid.set_states(states)
    assert not grid.frontier_mask().any()
    assert grid.nearest_frontier(*xy(grid, 30, 22), min_goal_m=1.0, **kwargs) is None
    assert grid.nearest_frontier(-10.0, -10.0, min_goal_m=1.0, **kwargs) is None  # off the grid


def test_turn_weight_prices_the_turn_to_face_a_goal():
    grid, states = corridor_grid()
    grid.set_states(states)
    kwargs = dict(min_goal_m=1.0, margin_cost=8.0, lethal_cost=500.0, heading_rad=math.pi)
    start = xy(grid, 30, 30)  # 2.0 m from the west end, 1.9 m from the east end, facing west
    assert grid.nearest_frontier(*start, **kwargs)[0] % grid.n == 49
    # Facing away from the east end costs π rad; at 0.33 m/rad that is 1.05 m more than 1.9 m.
    assert grid.nearest_frontier(*start, turn_cost_m_per_rad=0.33, **kwargs)[0] % grid.n == 10
    assert grid.nearest_frontier(*start, turn_cost_m_per_rad=0.01, **kwargs)[0] % grid.n == 49
