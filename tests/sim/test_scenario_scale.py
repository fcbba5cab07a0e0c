"""Loading and the reachability check scale: big worlds on a bounded grid, many targets in linear work,
and the same answers as the plain flood fill on every shipped scenario."""

from __future__ import annotations

import copy
import math
import time

import numpy as np
import pytest

from sim.generate import generate_rooms_and_corridors
from sim.geometry import point_segment_distance, points_in_polygon, segments_hit_edges
from sim.reachability import MAX_REACHABILITY_CELLS, reachability_cell_m, reachability_report
from sim.scenario import ScenarioError, load_scenario, parse_scenario, scenario_json, shipped_scenarios


def reference_report(scenario, active_radius_m=None, cell_m=0.1):
    """The plain check the fast one replaced: every cell against every edge, a step-by-step flood fill,
    every target against every reachable cell."""
    ws = scenario.workspace
    r_i = (
        active_radius_m
        if active_radius_m is not None
        else min(scenario.sensors.active.radius_m, scenario.sensors.fog_radius_m)
    )
    nx, ny = math.ceil(ws.width_m / cell_m), math.ceil(ws.height_m / cell_m)
    gx, gy = np.meshgrid((np.arange(nx) + 0.5) * cell_m, (np.arange(ny) + 0.5) * cell_m, indexing="ij")
    cells = np.stack([gx.ravel(), gy.ravel()], axis=1)
    a, b = ws.edge_arrays()
    clear = point_segment_distance(cells, a, b).min(axis=1) >= scenario.agent.radius_m
    for poly in ws.polygons():
        clear &= ~points_in_polygon(cells, poly)
    free = clear.reshape(nx, ny)
    sx, sy = scenario.start_pose[:2]
    reach = np.zeros_like(free)
    reach[min(int(sx / cell_m), nx - 1), min(int(sy / cell_m), ny - 1)] = True
    reach &= free
    while True:
        grown = reach.copy()
        grown[1:, :] |= reach[:-1, :]
        grown[:-1, :] |= reach[1:, :]
        grown[:, 1:] |= reach[:, :-1]
        grown[:, :-1] |= reach[:, 1:]
        grown &= free
        if np.array_equal(grown, reach):
            break
        reach = grown
    reachable = cells[reach.ravel()]
    out = []
    for t in scenario.targets:
        near = reachable[np.hypot(reachable[:, 0] - t.x_m, reachable[:, 1] - t.y_m) <= r_i]
        if (
            len(near) == 0
            or segments_hit_edges(near, np.repeat([[t.x_m, t.y_m]], len(near), 0), a, b).any(axis=1).all()
        ):
            out.append(t.id)
    return out


@pytest.mark.parametrize("name", ["lab-1", "lab-2", "lab-3", "human-study", "webots-a-15", "matlab-1"])
def test_same_answer_as_the_plain_check_with_targets_anywhere(name):
    data = scenario_json(load_scenario(name))
    rng = np.random.default_rng(7)
    w, h = data["workspace"]["width_m"], data["workspace"]["height_m"]
    polys = [np.array(o["vertices_m"]) for o in data["workspace"]["obstacles"]]
    for t in data["targets"]:
        while True:
            p = [float(rng.uniform(0.01, w - 0.01)), float(rng.uniform(0.01, h - 0.01))]
            if not any(points_in_polygon([p], q)[0] for q in polys):
                break
        t["position_m"] = p
    sc = parse_scenario(data, name)
    for r in (None, 0.25, 2.0):
        assert reachability_report(sc, active_radius_m=r) == reference_report(sc, active_radius_m=r)


@pytest.mark.parametrize("name", list(shipped_scenarios()))
def test_every_shipped_scenario_keeps_its_answer(name):
    sc = load_scenario(name)
    assert reachability_cell_m(sc.workspace) == 0.1
    assert reachability_report(sc) == reference_report(sc) == []


def test_big_world_is_checked_on_a_bounded_grid():
    data = generate_rooms_and_corridors(1, 4, width_m=2000.0, height_m=2000.0)
    sc = parse_scenario(data, "big")
    cell = reachability_cell_m(sc.workspace)
    assert cell == 0.4
    assert math.ceil(2000 / cell) ** 2 <= MAX_REACHABILITY_CELLS
    start = time.perf_counter()
    assert reachability_report(sc) == []
    assert time.perf_counter() - start < 60  # was > 4 min; ~1 s here


def many_targets(n: int) -> dict:
    """A 60 m × 60 m hall with three boxes and a sealed room; n targets in the open, one in the room."""
    rng = np.random.default_rng(0)
    boxes = [(10, 10, 12, 12), (30, 40, 32, 42), (45, 15, 47, 17)]
    walls = [(40, 40, 48, 40.2), (40, 47.8, 48, 48), (40, 40, 40.2, 48), (47.8, 40, 48, 48)]
    obstacles = [
        {"id": f"o{i}", "vertices_m": [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]}
        for i, (x0, y0, x1, y1) in enumerate(boxes + walls)
    ]
    pts = rng.uniform(0.5, 59.5, size=(2 * n, 2))
    ok = np.ones(len(pts), dtype=bool)
    for x0, y0, x1, y1 in [*boxes, (39.5, 39.5, 48.5, 48.5)]:
        ok &= ~(
            (pts[:, 0] > x0 - 0.3) & (pts[:, 0] < x1 + 0.3) & (pts[:, 1] > y0 - 0.3) & (pts[:, 1] < y1 + 0.3)
        )
    targets = [{"id": f"t{i}", "position_m": [float(x), float(y)]} for i, (x, y) in enumerate(pts[ok][:n])]
    targets.append({"id": "sealed", "position_m": [44.0, 44.0]})
    return {
        "format": "treasurehunt-scenario/1",
        "id": f"many-{n}",
        "workspace": {"width_m": 60.0, "height_m": 60.0, "obstacles": obstacles},
        "agent": {"start_pose": {"x_m": 1.0, "y_m": 1.0}},
        "targets": targets,
    }


def test_many_targets_load_and_check_in_linear_time():
    data = many_targets(100_000)
    start = time.perf_counter()
    sc = parse_scenario(data, "many")
    assert reachability_report(sc) == ["sealed"]
    assert time.perf_counter() - start < 60  # was > 4 min; ~5 s here


def test_inside_an_obstacle_is_still_reported_in_file_order():
    data = many_targets(20)
    bad = copy.deepcopy(data)
    bad["targets"][5]["position_m"] = [11.0, 11.0]  # inside o0
    bad["targets"][7]["class"] = "nonsense"
    with pytest.raises(
        ScenarioError, match=r"^x: targets\[5\]\.position_m: target 't5' at \(11\.0, 11\.0\) "
    ):
        parse_scenario(bad, "x")
    bad["targets"][3]["class"] = "nonsense"
    with pytest.raises(ScenarioError, match=r"^x: targets\[3\]\.class: "):
        parse_scenario(bad, "x")
    bad["targets"][3]["position_m"] = [31.0, 41.0]  # inside o1 and a bad class: the obstacle comes first
    with pytest.raises(ScenarioError, match=r"targets\[3\]\.position_m: .* lies inside obstacle 'o1'$"):
        parse_scenario(bad, "x")
