import itertools
import re

import numpy as np
import pytest

from sim.generate import (
    generate_corridor_rooms,
    generate_maze,
    generate_rooms_and_corridors,
    maze_passages,
    scenario_dict,
    wall,
)
from sim.geometry import points_in_polygon, segments_hit_edges
from sim.reachability import reachability_report
from sim.scenario import load_scenario, parse_scenario


def test_wall_with_doors_leaves_gaps():
    pieces = wall(0, 2, 10, 2, thickness_m=0.2, doors=[(3.0, 1.0), (8.0, 2.0)])
    spans = [(p[0][0], p[1][0]) for p in pieces]
    assert spans == [(0, 2.5), (3.5, 7.0), (9.0, 10.0)]
    assert all(p[0][1] == pytest.approx(1.9) and p[2][1] == pytest.approx(2.1) for p in pieces)
    vertical = wall(5, 0, 5, 4, doors=[(2.0, 1.0)])
    assert [(p[0][1], p[2][1]) for p in vertical] == [(0, 1.5), (2.5, 4.0)]
    with pytest.raises(ValueError, match="walls must be axis-aligned"):
        wall(0, 0, 1, 1)


@pytest.mark.parametrize("seed,rows,cols,n", [(0, 2, 3, 15), (1, 1, 2, 7), (2, 3, 3, 30)])
def test_generated_worlds_are_valid_and_observable(seed, rows, cols, n):
    data = generate_rooms_and_corridors(seed, n, rows=rows, cols=cols)
    sc = parse_scenario(data, data["id"])
    assert sc.n_targets == n and reachability_report(sc) == []
    assert generate_rooms_and_corridors(seed, n, rows=rows, cols=cols) == data


def test_generator_rejects_bad_arguments():
    with pytest.raises(ValueError, match="rows and cols must be >= 1, got rows=0, cols=2"):
        generate_rooms_and_corridors(0, 5, rows=0, cols=2)


def test_target_ids_are_shuffled_with_the_seed():
    a = generate_rooms_and_corridors(3, 12)
    ids = [t["id"] for t in a["targets"]]
    assert sorted(ids) == [f"t{i:02d}" for i in range(1, 13)]
    assert ids != sorted(ids)  # an id says nothing of the placement order (round-robin over rooms)
    assert ids == [t["id"] for t in generate_rooms_and_corridors(3, 12)["targets"]]


@pytest.mark.parametrize("name", ["webots-a-15", "webots-b-15", "matlab-1", "human-study"])
def test_shipped_robot_world_ids_are_not_in_design_order(name):
    ids = [t.id for t in load_scenario(name).targets]
    assert sorted(ids) == [f"t{i:02d}" for i in range(1, len(ids) + 1)]
    assert ids != sorted(ids)


def _probe_reachable(data, points):
    """Whether each point is reachable: observable within 0.3 m (about the body's radius) from reachable
    free space, in the generated world with `points` for targets."""
    ws = data["workspace"]
    start = data["agent"]["start_pose"]
    probe = scenario_dict(
        "probe",
        "probe",
        ws["width_m"],
        ws["height_m"],
        ws["obstacles"],
        points,
        (start["x_m"], start["y_m"], start["theta_deg"]),
    )
    return reachability_report(parse_scenario(probe, "probe"), active_radius_m=0.3) == []


@pytest.mark.parametrize(
    "generate,kwargs,prefix",
    [
        (generate_corridor_rooms, {}, "corridor"),
        (generate_corridor_rooms, {"rooms_per_side": 3, "length_m": 12.0, "furniture_p": 1.0}, "corridor"),
        (generate_maze, {}, "maze"),
        (generate_maze, {"cells_x": 4, "cells_y": 3, "cell_m": 2.5}, "maze"),
    ],
)
def test_new_families_are_seeded_valid_and_observable(generate, kwargs, prefix):
    data = generate(5, 20, **kwargs)
    assert data["id"] == f"{prefix}-s5-r20"
    sc = parse_scenario(data, data["id"])
    assert sc.n_targets == 20 and reachability_report(sc) == []
    assert generate(5, 20, **kwargs) == data
    other = generate(6, 20, **kwargs)
    assert other["workspace"] != data["workspace"] and other["targets"] != data["targets"]


def test_corridor_has_sixteen_closed_reachable_rooms_with_one_door_each():
    data = generate_corridor_rooms(4, 17, furniture_p=1.0)  # furniture wherever it fits: the hard case
    sc = parse_scenario(data, data["id"])
    assert (sc.workspace.width_m, sc.workspace.height_m) == (40.0, 11.0)
    assert sc.start_pose[:2] == (1.0, 5.5)
    centres = [(2.5 + 5 * c, y) for y in (2.0, 9.0) for c in range(8)]
    polys = sc.workspace.polygons()
    assert not any(points_in_polygon(np.array(centres), p).any() for p in polys)
    assert _probe_reachable(data, centres)
    a, b = sc.workspace.edge_arrays()
    for y in (2.0, 9.0):  # neighbouring rooms are closed to each other
        p = np.array([(2.5 + 5 * c, y) for c in range(7)])
        assert segments_hit_edges(p, p + np.array([5.0, 0.0]), a, b).any(axis=1).all()
    for y_wall in (4.0, 7.0):  # each corridor wall: one 1 m door per room
        pieces = sorted(
            (p[:, 0].min(), p[:, 0].max())
            for p in polys
            if np.allclose([p[:, 1].min(), p[:, 1].max()], [y_wall - 0.075, y_wall + 0.075])
        )
        gaps = [(hi, lo) for (_, hi), (lo, _) in itertools.pairwise(pieces)]
        assert pieces[0][0] == 0.0 and pieces[-1][1] == 40.0 and len(gaps) == 8
        assert all(lo - hi == pytest.approx(1.0) for hi, lo in gaps)
        assert sorted(int((hi + lo) / 2 // 5) for hi, lo in gaps) == list(range(8))
    # 17 targets, round-robin: one in each room and one in the corridor
    rooms = [int(t.x_m // 5) + (8 if t.y_m > 7 else 0) for t in sc.targets if not 4 < t.y_m < 7]
    assert sorted(rooms) == list(range(16))


@pytest.mark.parametrize("seed,cells_x,cells_y,n", [(0, 6, 6, 6), (9, 6, 6, 6), (3, 5, 2, 6), (1, 1, 1, 1)])
def test_maze_is_a_spanning_tree_of_its_cells(seed, cells_x, cells_y, n):
    data = generate_maze(seed, n, cells_x=cells_x, cells_y=cells_y)
    sc = parse_scenario(data, data["id"])
    assert (sc.workspace.width_m, sc.workspace.height_m) == (3.0 * cells_x, 3.0 * cells_y)
    assert sc.start_pose == (1.5, 1.5, 0.0)
    a, b = sc.workspace.edge_arrays()
    centre = {(i, j): (1.5 + 3 * i, 1.5 + 3 * j) for i in range(cells_x) for j in range(cells_y)}
    pairs = [(c, (c[0] + 1, c[1])) for c in centre if c[0] + 1 < cells_x]
    pairs += [(c, (c[0], c[1] + 1)) for c in centre if c[1] + 1 < cells_y]
    hit = segments_hit_edges(
        np.array([centre[p] for p, _ in pairs]), np.array([centre[q] for _, q in pairs]), a, b
    )
    open_pairs = {pair for pair, blocked in zip(pairs, hit.any(axis=1), strict=True) if not blocked}
    assert len(open_pairs) == cells_x * cells_y - 1
    assert open_pairs == maze_passages(np.random.default_rng(seed), cells_x, cells_y)
    # connected with n − 1 edges: a spanning tree; and every cell is reachable in the world itself
    seen, todo = {(0, 0)}, [(0, 0)]
    while todo:
        c = todo.pop()
        for p, q in open_pairs:
            for u, v in ((p, q), (q, p)):
                if u == c and v not in seen:
                    seen.add(v)
                    todo.append(v)
    assert seen == set(centre)
    assert _probe_reachable(data, list(centre.values()))


@pytest.mark.parametrize(
    "generate,kwargs,message",
    [
        (generate_corridor_rooms, {"n_targets": 0}, "n_targets must be >= 1, got 0"),
        (generate_corridor_rooms, {"seed": -1}, "seed must be a non-negative integer, got -1"),
        (generate_corridor_rooms, {"rooms_per_side": 0}, "rooms_per_side must be >= 1, got 0"),
        (generate_corridor_rooms, {"length_m": float("nan")}, "length_m must be a finite number > 0"),
        (generate_corridor_rooms, {"door_m": 0.3}, "door_m must be >= 0.6 m"),
        (generate_corridor_rooms, {"door_m": 4.9}, "door_m must be narrower than a room"),
        (generate_corridor_rooms, {"corridor_m": 1.0}, "corridor_m must leave a passage of >= 1 m"),
        (generate_corridor_rooms, {"width_m": 5.0}, "width_m 5 leaves rooms 1 m deep"),
        (generate_corridor_rooms, {"rooms_per_side": 40}, "length_m 40 leaves rooms 1 m wide"),
        (generate_corridor_rooms, {"furniture_p": 1.5}, "furniture_p must be a probability from 0 to 1"),
        (generate_corridor_rooms, {"thickness_m": -0.1}, "thickness_m must be a finite number > 0"),
        (generate_maze, {"n_targets": 0}, "n_targets must be >= 1, got 0"),
        (generate_maze, {"cells_x": 0}, "cells_x must be >= 1, got 0"),
        (generate_maze, {"cells_y": -2}, "cells_y must be >= 1, got -2"),
        (generate_maze, {"cell_m": float("inf")}, "cell_m must be a finite number > 0"),
        (generate_maze, {"cell_m": 1.0}, "cell_m must leave passages of >= 1 m"),
    ],
)
def test_new_families_reject_bad_arguments(generate, kwargs, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        generate(**{"seed": 0, "n_targets": 5, **kwargs})
