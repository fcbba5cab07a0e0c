"""Roadmaps: paths keep the clearance from every obstacle, cells tile the free space, both Dijkstra
backends agree, observation poses see their target, and an unreachable target is reported as such."""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import LineString, Polygon, box

from sim.episode import Episode
from sim.scenario import load_scenario
from strategies.planning import roadmap as rm

W, H = 10.0, 8.0
CLEARANCE = 0.25


@st.composite
def maps(draw):
    """A W × H workspace with 1–6 obstacles: rectangles, some rotated."""
    polys = []
    for _ in range(draw(st.integers(1, 6))):
        cx = draw(st.floats(1.0, W - 1.0))
        cy = draw(st.floats(1.0, H - 1.0))
        w = draw(st.floats(0.1, 3.0))
        h = draw(st.floats(0.1, 3.0))
        angle = draw(st.sampled_from([0.0, 0.0, 17.0, 45.0, 80.0]))
        rect = shapely.affinity.rotate(box(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2), angle)
        polys.append(tuple(rect.exterior.coords)[:-1])
    boundary = ((0.0, 0.0), (W, 0.0), (W, H), (0.0, H))
    return [*polys, boundary]


def _keeps_clearance(free: rm.FreeSpace, polygons, a: np.ndarray, b: np.ndarray) -> None:
    """Every segment a[i]–b[i] stays ≥ the clearance from each obstacle and inside the shrunk workspace."""
    obstacles = shapely.union_all([Polygon(p) for p in polygons[:-1]])
    inner = box(0, 0, W, H).buffer(-CLEARANCE + 1e-6, join_style="mitre")
    lines = shapely.linestrings(np.stack((a, b), axis=1))
    assert np.all(shapely.distance(obstacles, lines) >= CLEARANCE - 1e-6)
    assert np.all(shapely.covers(inner, lines))


@settings(max_examples=40, deadline=None)
@given(maps(), st.integers(0, 2**16))
def test_prm_and_cell_edges_and_paths_never_cross_an_inflated_obstacle(polygons, seed):
    free = rm.free_space_from_polygons(polygons, CLEARANCE)
    rng = np.random.default_rng(seed)
    queries = rng.uniform((0, 0), (W, H), size=(6, 2))
    for roadmap in (rm.build_prm(free, n_samples=150, k=8, rng=rng), rm.build_cells(free)):
        graph, ids = roadmap.connect(queries)
        if len(graph.edges) == 0:
            continue
        nodes = graph.nodes_m
        _keeps_clearance(free, polygons, nodes[graph.edges[:, 0]], nodes[graph.edges[:, 1]])
        dist, pred = rm.shortest_paths(graph, ids[:1])
        for target in ids[1:]:
            path = rm.path_nodes(pred[0], int(target))
            if not math.isfinite(dist[0, target]):
                assert path == [int(target)]  # no predecessor: unreachable
                continue
            assert path[0] == ids[0] and path[-1] == target
            pts = nodes[path]
            if len(pts) > 1:
                _keeps_clearance(free, polygons, pts[:-1], pts[1:])
            assert dist[0, target] == pytest.approx(np.hypot(*np.diff(pts, axis=0).T).sum(), rel=1e-9)


@settings(max_examples=40, deadline=None)
@given(maps())
def test_cells_are_convex_and_tile_the_free_space(polygons):
    free = rm.free_space_from_polygons(polygons, CLEARANCE)
    cells = rm.decompose(free)
    areas = np.array([c.area for c in cells])
    assert areas.sum() == pytest.approx(free.area_m2, rel=1e-9, abs=1e-9)
    assert shapely.union_all(cells).symmetric_difference(free.region).area < 1e-6
    for c in cells:  # convex: a trapezoid (or triangle)
        assert c.convex_hull.area == pytest.approx(c.area, rel=1e-9, abs=1e-12)


@settings(max_examples=25, deadline=None)
@given(maps(), st.integers(0, 2**16))
def test_csgraph_and_networkx_give_the_same_distances(polygons, seed):
    free = rm.free_space_from_polygons(polygons, CLEARANCE)
    roadmap = rm.build_prm(free, n_samples=120, k=6, rng=np.random.default_rng(seed))
    if roadmap.n_nodes == 0:
        return
    sources = np.arange(min(5, roadmap.n_nodes))
    d1, _ = rm.shortest_paths(roadmap, sources, backend="csgraph")
    d2, _ = rm.shortest_paths(roadmap, sources, backend="networkx")
    np.testing.assert_allclose(d1, d2, rtol=1e-12)


def test_the_prm_repeats_itself_under_a_seed_and_varies_across_seeds():
    free = rm.free_space_from_polygons(
        [((4, 3), (6, 3), (6, 5), (4, 5)), ((0, 0), (W, 0), (W, H), (0, H))], 0.2
    )
    a = rm.build_prm(free, n_samples=100, k=5, rng=np.random.default_rng(3))
    b = rm.build_prm(free, n_samples=100, k=5, rng=np.random.default_rng(3))
    c = rm.build_prm(free, n_samples=100, k=5, rng=np.random.default_rng(4))
    np.testing.assert_array_equal(a.nodes_m, b.nodes_m)
    np.testing.assert_array_equal(a.edges, b.edges)
    assert a.n_nodes == 100 and np.all(free.contains(a.nodes_m))
    assert not np.array_equal(a.nodes_m, c.nodes_m)


def test_a_target_in_a_closed_room_has_poses_but_no_path_to_them():
    room = [((5, 3), (8, 3), (8, 3.2), (5, 3.2)), ((5, 6), (8, 6), (8, 6.2), (5, 6.2))]
    room += [((5, 3), (5.2, 3), (5.2, 6.2), (5, 6.2)), ((7.8, 3), (8, 3), (8, 6.2), (7.8, 6.2))]
    free = rm.free_space_from_polygons([*room, ((0, 0), (W, 0), (W, H), (0, H))], CLEARANCE)
    poses = rm.observation_candidates(free, (6.5, 4.6), active_radius_m=1.5)
    assert len(poses) > 0  # inside the room, the target can be seen …
    for roadmap in (
        rm.build_prm(free, n_samples=300, k=10, rng=np.random.default_rng(0)),
        rm.build_cells(free),
    ):
        graph, ids = roadmap.connect(np.vstack(([[1.0, 1.0]], poses)))
        dist, _ = rm.shortest_paths(graph, ids[:1])
        assert np.all(np.isinf(dist[0, ids[1:]]))  # … but not reached from outside
    # A target inside an obstacle has no pose at all.
    assert len(rm.observation_candidates(free, (5.1, 4.0), active_radius_m=0.1, radius_fracs=(0.5,))) == 0


@settings(max_examples=30, deadline=None)
@given(maps(), st.floats(0.5, W - 0.5), st.floats(0.5, H - 0.5))
def test_observation_candidates_are_free_within_reach_and_in_sight(polygons, tx, ty):
    free = rm.free_space_from_polygons(polygons, CLEARANCE)
    poses = rm.observation_candidates(free, (tx, ty), active_radius_m=1.5, radius_fracs=(0.45, 0.7))
    obstacles = shapely.union_all([Polygon(p) for p in polygons[:-1]])
    for x, y in poses:
        assert math.hypot(x - tx, y - ty) <= 0.7 * 1.5 + 1e-9
        assert free.contains(np.array([[x, y]]))[0]
        assert not LineString([(x, y), (tx, ty)]).intersects(obstacles)


def test_free_space_from_a_grid_keeps_the_occupied_cells_out():
    states = np.zeros((40, 40), dtype=np.int8)
    states[5:35, 5:35] = 1  # free
    states[18:22, 10:30] = 2  # a wall of occupied cells
    free = rm.free_space_from_grid(
        states, cell_m=0.1, corner_m=(0.0, 0.0), occupied=2, unknown=0, clearance_m=0.2
    )
    wall = box(1.0, 1.8, 3.0, 2.2)
    assert free.region.distance(wall) >= 0.2 - 1e-9
    assert free.contains(np.array([[2.0, 1.0], [2.0, 3.0]])).all()
    assert not free.line_of_sight(np.array([[2.0, 1.0]]), np.array([[2.0, 3.0]]))[0]
    with pytest.raises(ValueError, match="no known cell"):
        rm.free_space_from_grid(
            np.zeros((5, 5)), cell_m=0.1, corner_m=(0, 0), occupied=2, unknown=0, clearance_m=0.2
        )


@pytest.mark.parametrize("name", ["human-study", "webots-a-15", "webots-b-7"])
def test_shipped_known_maps_give_connected_roadmaps(name):
    scenario = load_scenario(name)
    obs = Episode(scenario, "none", 0, known_map=True).reset()
    free = rm.free_space_from_polygons(obs.obstacle_map, scenario.agent.radius_m + 0.05)
    cells = rm.build_cells(free)
    assert sum(c.area for c in cells.cells) == pytest.approx(free.area_m2, rel=1e-9)
    graph, ids = cells.connect(np.array([obs.pose[:2]]))
    dist, _ = rm.shortest_paths(graph, ids)
    assert np.isfinite(dist[0, : cells.n_nodes]).mean() > 0.9  # the free space is (nearly) all one piece


def test_bad_input_is_refused_with_the_value():
    boundary = ((0, 0), (W, 0), (W, H), (0, H))
    with pytest.raises(ValueError, match=r"clearance_m.*-1"):
        rm.free_space_from_polygons([boundary], -1)
    with pytest.raises(ValueError, match="polygon 0"):
        rm.free_space_from_polygons([((0, 0), (1, 1), (0, 1), (1, 0))], 0.1)
    free = rm.free_space_from_polygons([boundary], 0.1)
    with pytest.raises(ValueError, match=r"n_samples.*0"):
        rm.build_prm(free, n_samples=0, k=3, rng=np.random.default_rng(0))
    roadmap = rm.build_cells(free)
    with pytest.raises(ValueError, match=r"backend 'bellman'"):
        rm.shortest_paths(roadmap, [0], backend="bellman")
    with pytest.raises(ValueError, match="active_radius_m"):
        rm.observation_candidates(free, (1, 1), active_radius_m=0.0)


def test_parallel_edges_count_once_at_their_shortest_in_both_backends():
    free = rm.free_space_from_polygons([((0, 0), (5, 0), (5, 5), (0, 5))], 0.1)
    nodes = np.array([[1.0, 1.0], [2.0, 1.0], [3.0, 1.0]])
    edges = np.array([[0, 1], [1, 0], [0, 1], [1, 2]])
    roadmap = rm.Roadmap("prm", free, nodes, edges, np.array([5.0, 1.0, 2.0, 1.0]))
    for backend in rm.BACKENDS:
        dist, pred = rm.shortest_paths(roadmap, [0], backend=backend)
        np.testing.assert_array_equal(dist, [[0.0, 1.0, 2.0]])
        assert rm.path_nodes(pred[0], 2) == [0, 1, 2]


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_grid_free_space_is_the_union_of_its_occupied_row_runs(seed):
    """The runs of occupied cells are found in whole arrays (one Python-level box per run was half of
    prm-explore's time): the obstacles are exactly the union of one box per row run, as before."""
    rng = np.random.default_rng(seed)
    states = rng.choice([0, 1, 2], size=(40, 60), p=[0.3, 0.5, 0.2]).astype(np.int8)
    states[0, 0] = 1  # something known
    x0, y0, cell = -2.0, 1.5, 0.1
    runs = []
    for i, row in enumerate(states == 2):
        j = 0
        while j < len(row):
            if row[j]:
                k = j
                while k < len(row) and row[k]:
                    k += 1
                runs.append(box(x0 + j * cell, y0 + i * cell, x0 + k * cell, y0 + (i + 1) * cell))
                j = k
            else:
                j += 1
    free = rm.free_space_from_grid(
        states, cell_m=cell, corner_m=(x0, y0), occupied=2, unknown=0, clearance_m=0.2
    )
    assert free.obstacles.equals_exact(shapely.union_all(runs), 0.0)


def _fresh(states: np.ndarray, **kwargs) -> rm.FreeSpace:
    return rm.free_space_from_grid(states, **kwargs)


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_a_growing_grid_gives_the_free_space_a_fresh_build_gives(seed):
    """`GridFreeSpace` carries the last union over (the union of every box again was the largest
    cost of prm-explore's re-plans): as the known and occupied cells grow, each build covers the same
    points as a fresh one, an unchanged grid gives the last result back, and a grid that lost an occupied
    cell is built afresh."""
    rng = np.random.default_rng(seed)
    kwargs = dict(cell_m=0.1, corner_m=(-2.0, 1.5), occupied=2, unknown=0, clearance_m=0.2)
    builder = rm.GridFreeSpace(**kwargs)
    states = np.zeros((40, 60), dtype=np.int8)
    states[18:22, 28:32] = 1
    for _ in range(6):
        i, j = rng.integers(4, 36), rng.integers(4, 56)  # a scan: a patch seen, some of it hit
        patch = states[i - 4 : i + 4, j - 4 : j + 4]
        seen = rng.choice([1, 2], size=patch.shape, p=[0.7, 0.3]).astype(np.int8)
        patch[:] = np.maximum(patch, seen)  # occupied stays occupied, as in the online grid
        built, fresh = builder.build(states.copy()), _fresh(states, **kwargs)
        assert built.region.symmetric_difference(fresh.region).area < 1e-9
        assert built.obstacles.equals(fresh.obstacles)
        xy = rng.uniform((-2.0, 1.5), (4.0, 5.5), size=(500, 2))
        assert np.array_equal(built.contains(xy), fresh.contains(xy))
        assert builder.build(states.copy()) is built
    states[states == 2] = 1  # every occupied cell freed (a hand-made grid)
    states[0, 0] = 2
    assert builder.build(states).obstacles.equals(_fresh(states, **kwargs).obstacles)


def test_the_prm_joins_each_sample_pair_once_in_order():
    """The pairs are made distinct through one integer key each: the same pairs, in the same order, as the
    row-wise np.unique it replaced."""
    free = rm.free_space_from_polygons(
        [[(0, 0), (8, 0), (8, 6), (0, 6)], [(3, 2), (5, 2), (5, 4), (3, 4)]], 0.3
    )
    prm = rm.build_prm(free, n_samples=300, k=10, rng=np.random.default_rng(3))
    from scipy.spatial import cKDTree

    _, near = cKDTree(prm.nodes_m).query(prm.nodes_m, k=11)
    i, j = np.repeat(np.arange(len(prm.nodes_m)), 10), near[:, 1:].ravel()
    pairs = np.unique(np.sort(np.stack((i, j), axis=1), axis=1), axis=0)
    pairs = pairs[free.segments_free(prm.nodes_m[pairs[:, 0]], prm.nodes_m[pairs[:, 1]])]
    assert np.array_equal(prm.edges, pairs)
