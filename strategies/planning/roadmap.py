"""Roadmaps on the inflated obstacle map: PRM and vertical cell decomposition, shortest paths, and
observation poses — the geometry of the §Money planners.

| step | function | gives |
|---|---|---|
| free space of the body's centre | `free_space_from_polygons` (known), `free_space_from_grid` | `FreeSpace` |
| a roadmap | `build_prm`, `build_cells` | `Roadmap`: nodes, straight free edges |
| query points on it | `Roadmap.connect` | a new `Roadmap` with the points joined |
| shortest paths | `shortest_paths(roadmap, sources, backend=...)` | distances, predecessors |
| where a target can be read | `observation_candidates` | poses in reach, free, in sight |

`FreeSpace` is the workspace shrunk and the obstacles grown by the clearance (body radius + margin).

Contract: every edge of a `Roadmap` is a straight segment covered by `FreeSpace.region`, so every path
keeps at least the clearance (body radius + margin) from every obstacle and the workspace boundary.
Inflation uses mitred joins: a mitred offset contains the round one, so it is conservative, and it keeps
a grown rectangle a rectangle (few vertices, hence few cells).

- **PRM**: `n_samples` points drawn uniformly (seeded generator) in the free space, each joined to its
  `k` nearest neighbours (scipy's KD-tree) when the segment is free (shapely, vectorised).
- **Cells**: a vertical (trapezoidal) decomposition. The free polygon is cut into slabs at every vertex
  abscissa; each connected piece of a slab is a cell. No vertex lies strictly inside a slab, so a piece is
  bounded by two vertical lines and two edges that cross the slab: a trapezoid, hence convex. Two cells
  are adjacent when they share a boundary of positive length (on a slab line); its midpoint is a
  waypoint. Nodes are the waypoints; within a cell every pair of its waypoints is joined (convexity
  makes the segment free). The union of the cells is the free space (tested by area).
- **Queries** (the agent, observation poses) join the roadmap by free segments: to their `k_connect`
  nearest nodes (PRM) or to the waypoints of the cells that contain them (cells), and to each other
  within `join_radius_m` when the segment between them is free.
- **Dijkstra** is scipy.sparse.csgraph's (default) or networkx's; both give the same distances
  (benchmarks/bench_roadmap.py measures them: csgraph is the faster one on these graphs, with no Python
  per edge, so it is the default).
- **Observation poses**: rings of candidates around a target at `radius_fracs` × S_I's radius; a
  candidate counts when the body fits there (in the free space) and the segment to the target meets no
  obstacle (line of sight). Facing the target puts it on the sector's bisector, so it lies in S_I.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import shapely
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree
from shapely.geometry import Polygon, box
from shapely.geometry.base import BaseGeometry

BACKENDS = ("csgraph", "networkx")
_EPS = 1e-9


@dataclass(frozen=True, eq=False)
class FreeSpace:
    """Where the body's centre may be: `region` (polygon(s)); `obstacles`: what blocks motion and sight."""

    region: BaseGeometry
    obstacles: BaseGeometry
    clearance_m: float

    def __post_init__(self) -> None:
        shapely.prepare(self.region)
        shapely.prepare(self.obstacles)

    @property
    def area_m2(self) -> float:
        return float(self.region.area)

    def contains(self, xy: np.ndarray) -> np.ndarray:
        """(m,) bool: which points (m, 2) are in the free space (its boundary included)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return shapely.intersects_xy(self.region, xy[:, 0], xy[:, 1])

    def segments_free(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(m,) bool: which segments a[i]–b[i] lie in the free space."""
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        if len(a) == 0:
            return np.zeros(0, dtype=bool)
        lines = shapely.linestrings(np.stack((a, b), axis=1))
        return shapely.covers(self.region, lines)

    def line_of_sight(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """(m,) bool: which segments a[i]–b[i] meet no obstacle (sight is blocked by the obstacles, not
        by the inflation)."""
        a = np.asarray(a, dtype=float).reshape(-1, 2)
        b = np.asarray(b, dtype=float).reshape(-1, 2)
        if len(a) == 0:
            return np.zeros(0, dtype=bool)
        lines = shapely.linestrings(np.stack((a, b), axis=1))
        return ~shapely.intersects(self.obstacles, lines)


def _check_clearance(clearance_m: float) -> None:
    if not (isinstance(clearance_m, int | float) and math.isfinite(clearance_m) and clearance_m >= 0):
        raise ValueError(f"clearance_m must be a finite number >= 0, got {clearance_m!r}")


def _grow(geometry: BaseGeometry, distance_m: float) -> BaseGeometry:
    return shapely.buffer(geometry, distance_m, join_style="mitre", mitre_limit=2.0)


def free_space_from_polygons(
    polygons: Sequence[Sequence[tuple[float, float]]], clearance_m: float
) -> FreeSpace:
    """The free space of a known map (`Observation.obstacle_map`): the polygon that contains all the
    others is the workspace boundary, the rest are obstacles."""
    _check_clearance(clearance_m)
    shapes = [Polygon(p) for p in polygons]
    if not shapes:
        raise ValueError("an obstacle map needs at least the workspace boundary polygon, got none")
    for i, s in enumerate(shapes):
        if not s.is_valid or s.area <= 0:
            raise ValueError(f"obstacle map polygon {i} is not a valid polygon: {list(polygons[i])!r}")
    outer = max(range(len(shapes)), key=lambda i: shapes[i].area)
    boundary = shapes[outer]
    obstacles = shapely.union_all([s for i, s in enumerate(shapes) if i != outer])
    region = _grow(boundary, -clearance_m).difference(_grow(obstacles, clearance_m))
    walls = boundary.exterior.buffer(_EPS).union(obstacles)  # sight stops at the boundary too
    return FreeSpace(region, walls, float(clearance_m))


def free_space_from_grid(
    states: np.ndarray,
    *,
    cell_m: float,
    corner_m: tuple[float, float],
    occupied: int,
    unknown: int,
    clearance_m: float,
) -> FreeSpace:
    """The free space of an occupancy grid built online (rows along y; `corner_m` = the (x, y) of cell
    (0, 0)'s lower-left corner). Occupied cells are obstacles; unknown cells are taken as free (optimistic:
    a path through them is re-planned once the rays see what is there), within the box around the known
    cells grown by the clearance. (`GridFreeSpace` makes the same free space again and again as a map
    grows, for less.)"""
    return GridFreeSpace(
        cell_m=cell_m, corner_m=corner_m, occupied=occupied, unknown=unknown, clearance_m=clearance_m
    ).build(states)


class GridFreeSpace:
    """`free_space_from_grid` for one growing map, re-made at each re-plan for a fraction of the cost.

    An online occupancy grid only gains occupied cells (a cell once hit stays occupied: `_scan`), so the
    obstacles of a build are those of the last one plus the cells occupied since: the union is made of
    the last union and the new cells' boxes, not of every box again (that union was ~14 of the 23 ms a
    build took on a 20 m map, the largest cost of prm-explore's re-plans). An unchanged grid
    gives the last `FreeSpace` back. A grid that lost an occupied cell (a hand-made one) is built afresh.
    The result covers the same points as a fresh build (its vertices may differ: collinear ones are not
    merged across builds); tests/strategies/planning/test_roadmap.py checks both.
    """

    def __init__(
        self, *, cell_m: float, corner_m: tuple[float, float], occupied: int, unknown: int, clearance_m: float
    ) -> None:
        _check_clearance(clearance_m)
        self.cell_m, self.corner_m = float(cell_m), (float(corner_m[0]), float(corner_m[1]))
        self.occupied, self.unknown, self.clearance_m = occupied, unknown, float(clearance_m)
        self._occ: np.ndarray | None = None  # the occupied cells of the last build
        self._obstacles: BaseGeometry | None = None
        self._last: tuple[tuple[int, int, int, int], FreeSpace] | None = None  # (known cells' box, result)

    def _boxes(self, mask: np.ndarray) -> np.ndarray:
        """Runs of cells along each row become one box each: far fewer shapes to merge. The runs are found
        and the boxes made in whole arrays (one Python-level box per run cost ~0.7 s a re-plan)."""
        x0, y0 = self.corner_m
        c = self.cell_m
        occ = np.zeros((mask.shape[0], mask.shape[1] + 2), dtype=bool)
        occ[:, 1:-1] = mask
        rows, cols = np.nonzero(occ[:, 1:] != occ[:, :-1])  # row-major: each run's start, then its end
        rows, a, b = rows[::2], cols[::2], cols[1::2]
        return shapely.box(x0 + a * c, y0 + rows * c, x0 + b * c, y0 + (rows + 1) * c)

    def build(self, states: np.ndarray) -> FreeSpace:
        states = np.asarray(states)
        known = np.argwhere(states != self.unknown)
        if len(known) == 0:
            raise ValueError("the occupancy grid has no known cell yet: nothing to plan on")
        (i_lo, j_lo), (i_hi, j_hi) = known.min(axis=0), known.max(axis=0) + 1
        extent = (int(i_lo), int(j_lo), int(i_hi), int(j_hi))
        occ = states == self.occupied
        grown = self._occ is not None and self._occ.shape == occ.shape and not (self._occ & ~occ).any()
        if grown and self._last is not None and self._last[0] == extent and np.array_equal(occ, self._occ):
            return self._last[1]
        if grown:
            new = self._boxes(occ & ~self._occ)
            obstacles = (
                shapely.union_all(np.concatenate(([self._obstacles], new))) if len(new) else self._obstacles
            )
        else:
            boxes = self._boxes(occ)
            obstacles = shapely.union_all(boxes) if len(boxes) else Polygon()
        x0, y0 = self.corner_m
        c, r = self.cell_m, self.clearance_m
        bounds = box(x0 + j_lo * c - r, y0 + i_lo * c - r, x0 + j_hi * c + r, y0 + i_hi * c + r)
        region = bounds.difference(_grow(obstacles, r)) if not obstacles.is_empty else bounds
        free = FreeSpace(region, obstacles, r)
        self._occ, self._obstacles, self._last = occ, obstacles, (extent, free)
        return free


@dataclass(frozen=True, eq=False)
class Roadmap:
    """A graph in the free space: `nodes_m` (m, 2), undirected `edges` (e, 2) with `lengths_m` (e,).

    `cells` (cell decomposition only) are the convex cells and `cell_nodes[c]` the waypoints on cell c's
    boundary; `n_base` nodes belong to the roadmap, the rest were added by `connect`.
    """

    kind: str  # "prm" or "cells"
    free: FreeSpace
    nodes_m: np.ndarray
    edges: np.ndarray
    lengths_m: np.ndarray
    k_connect: int = 10
    cells: tuple[Polygon, ...] = ()
    cell_nodes: tuple[tuple[int, ...], ...] = ()
    n_base: int = field(default=-1)

    def __post_init__(self) -> None:
        if self.n_base < 0:
            object.__setattr__(self, "n_base", len(self.nodes_m))

    @property
    def n_nodes(self) -> int:
        return len(self.nodes_m)

    def connect(self, points_m: np.ndarray, *, join_radius_m: float = 3.0) -> tuple[Roadmap, np.ndarray]:
        """The roadmap with `points_m` (q, 2) added as nodes, and their node indices; query points closer
        than `join_radius_m` are also joined directly. A point outside the free space is added unconnected
        (a path to it does not exist)."""
        pts = np.asarray(points_m, dtype=float).reshape(-1, 2)
        base = self.nodes_m[: self.n_base]
        first = self.n_nodes
        ids = np.arange(first, first + len(pts))
        inside = self.free.contains(pts) if len(pts) else np.zeros(0, dtype=bool)
        pairs: list[np.ndarray] = []
        if len(pts) and self.n_base:
            if self.kind == "cells":
                tree = shapely.STRtree(self.cells)
                p_idx, c_idx = tree.query(shapely.points(pts), predicate="intersects")
                cand = [
                    (q, n) for q, c in zip(p_idx, c_idx, strict=True) if inside[q] for n in self.cell_nodes[c]
                ]
                if cand:
                    pairs.append(np.array(sorted(set(cand)), dtype=np.int64).reshape(-1, 2))
            else:
                k = min(self.k_connect, self.n_base)
                _, near = cKDTree(base).query(pts[inside], k=k)
                near = np.asarray(near).reshape(int(inside.sum()), k)
                q = np.repeat(np.flatnonzero(inside), k)
                pairs.append(np.stack((q, near.ravel()), axis=1))
        new_edges, new_lengths = [], []
        if pairs:
            pq = np.concatenate(pairs)
            a, b = pts[pq[:, 0]], base[pq[:, 1]]
            ok = self.free.segments_free(a, b)
            new_edges.append(np.stack((ids[pq[ok, 0]], pq[ok, 1]), axis=1))
            new_lengths.append(np.hypot(*(a[ok] - b[ok]).T))
        # Query points to each other within `join_radius_m`, when the segment between them is free (all
        # pairs would be q² segment tests: 10⁵ for 30 targets' candidates).
        pairs_q = cKDTree(pts).query_pairs(join_radius_m, output_type="ndarray") if len(pts) > 1 else None
        if pairs_q is None or len(pairs_q) == 0:
            pairs_q = np.zeros((0, 2), dtype=np.int64)
        qi, qj = pairs_q[:, 0], pairs_q[:, 1]
        both = inside[qi] & inside[qj]
        qi, qj = qi[both], qj[both]
        ok = self.free.segments_free(pts[qi], pts[qj])
        new_edges.append(np.stack((ids[qi[ok]], ids[qj[ok]]), axis=1))
        new_lengths.append(np.hypot(*(pts[qi[ok]] - pts[qj[ok]]).T))
        return (
            Roadmap(
                self.kind,
                self.free,
                np.concatenate((self.nodes_m, pts)),
                np.concatenate((self.edges, *new_edges)).astype(np.int64).reshape(-1, 2),
                np.concatenate((self.lengths_m, *new_lengths)),
                self.k_connect,
                self.cells,
                self.cell_nodes,
                self.n_base,
            ),
            ids,
        )


def _check_positive_int(name: str, value: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name} must be an integer >= 1, got {value!r}")


def build_prm(free: FreeSpace, *, n_samples: int, k: int, rng: np.random.Generator) -> Roadmap:
    """A PRM: `n_samples` seeded uniform samples of the free space, each joined to its k nearest
    neighbours by free segments. An empty free space gives an empty roadmap."""
    _check_positive_int("n_samples", n_samples)
    _check_positive_int("k", k)
    if free.region.is_empty or free.area_m2 <= 0:
        return Roadmap("prm", free, np.zeros((0, 2)), np.zeros((0, 2), np.int64), np.zeros(0), k)
    x_lo, y_lo, x_hi, y_hi = free.region.bounds
    fill = free.area_m2 / max((x_hi - x_lo) * (y_hi - y_lo), _EPS)
    samples: list[np.ndarray] = []
    have = 0
    for _ in range(50):  # rejection sampling: enough draws for the fill ratio, a few rounds at most
        draw = rng.uniform((x_lo, y_lo), (x_hi, y_hi), size=(int(1.5 * (n_samples - have) / fill) + 8, 2))
        keep = draw[free.contains(draw)]
        samples.append(keep)
        have += len(keep)
        if have >= n_samples:
            break
    nodes = np.concatenate(samples)[:n_samples]
    kk = min(k + 1, len(nodes))
    _, near = cKDTree(nodes).query(nodes, k=kk)
    near = np.asarray(near).reshape(len(nodes), kk)
    i = np.repeat(np.arange(len(nodes)), kk - 1)
    j = near[:, 1:].ravel()
    # The distinct pairs (lo, hi) in lexicographic order, as one integer key each (np.unique on rows sorts
    # a structured view: ~4 ms of a 9 ms build for 500 samples).
    n = len(nodes)
    keys = np.unique(np.minimum(i, j).astype(np.int64) * n + np.maximum(i, j))
    pairs = np.stack((keys // n, keys % n), axis=1)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    ok = free.segments_free(nodes[pairs[:, 0]], nodes[pairs[:, 1]])
    pairs = pairs[ok]
    lengths = np.hypot(*(nodes[pairs[:, 0]] - nodes[pairs[:, 1]]).T)
    return Roadmap("prm", free, nodes, pairs.astype(np.int64).reshape(-1, 2), lengths, k)


def _vertex_xs(geometry: BaseGeometry) -> np.ndarray:
    coords = shapely.get_coordinates(shapely.boundary(geometry))
    xs = np.unique(coords[:, 0])
    keep = np.concatenate(([True], np.diff(xs) > 1e-7))  # abscissae closer than this are one slab line
    return xs[keep]


def decompose(free: FreeSpace) -> list[Polygon]:
    """The vertical (trapezoidal) decomposition of the free space: convex cells, slab by slab, left to
    right, each slab's pieces bottom to top."""
    region = free.region
    if region.is_empty:
        return []
    xs = _vertex_xs(region)
    _, y_lo, _, y_hi = region.bounds
    slabs = [box(a, y_lo - 1.0, b, y_hi + 1.0) for a, b in itertools.pairwise(xs)]
    cells: list[Polygon] = []
    for piece in shapely.intersection(region, np.array(slabs, dtype=object)):
        parts = [p for p in shapely.get_parts(piece) if isinstance(p, Polygon) and p.area > 1e-10]
        cells += sorted(parts, key=lambda p: p.bounds[1])
    return cells


def build_cells(free: FreeSpace) -> Roadmap:
    """The cell-decomposition roadmap: waypoints at the midpoints of shared cell boundaries, joined
    within each cell."""
    cells = decompose(free)
    if not cells:
        return Roadmap("cells", free, np.zeros((0, 2)), np.zeros((0, 2), np.int64), np.zeros(0))
    bounds = np.array([c.bounds for c in cells])
    nodes: list[tuple[float, float]] = []
    members: list[list[int]] = [[] for _ in cells]
    by_left: dict[float, list[int]] = {}
    for c, b in enumerate(bounds):
        by_left.setdefault(round(b[0], 7), []).append(c)
    for c, b in enumerate(bounds):
        for d in by_left.get(round(b[2], 7), ()):  # cells whose left side lies on c's right side
            if bounds[d, 3] < b[1] or bounds[d, 1] > b[3]:
                continue
            shared = cells[c].intersection(cells[d])
            if shared.length <= 1e-7:
                continue
            mid = shared.interpolate(0.5, normalized=True)
            members[c].append(len(nodes))
            members[d].append(len(nodes))
            nodes.append((mid.x, mid.y))
    nodes_m = np.array(nodes, dtype=float).reshape(-1, 2)
    pairs = [(a, b) for m in members for i, a in enumerate(m) for b in m[i + 1 :]]
    edges = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    lengths = np.hypot(*(nodes_m[edges[:, 0]] - nodes_m[edges[:, 1]]).T) if len(edges) else np.zeros(0)
    return Roadmap(
        "cells",
        free,
        nodes_m,
        edges,
        lengths,
        cells=tuple(cells),
        cell_nodes=tuple(tuple(m) for m in members),
    )


def shortest_paths(
    roadmap: Roadmap, sources: Sequence[int] | np.ndarray, *, backend: str = "csgraph"
) -> tuple[np.ndarray, np.ndarray]:
    """Dijkstra from each source: distances (s, m) in metres (inf = unreachable) and predecessors (s, m)
    (−1 at a source and where unreachable)."""
    if backend not in BACKENDS:
        raise ValueError(f"unknown shortest-path backend {backend!r}; expected one of {list(BACKENDS)}")
    sources = np.asarray(sources, dtype=np.int64).reshape(-1)
    m = roadmap.n_nodes
    if np.any((sources < 0) | (sources >= m)):
        raise ValueError(f"source nodes must be in 0..{m - 1}, got {sources.tolist()!r}")
    if backend == "networkx":
        return networkx_dijkstra(networkx_graph(roadmap), m, sources)
    e = roadmap.edges
    # Zero-length edges would vanish from a sparse matrix: give them a negligible positive length.
    w = np.maximum(roadmap.lengths_m, 1e-12)
    # Both directions given, searched as directed: the same answer as directed=False, which
    # symmetrises the matrix on every call (measured 1.6× slower on a 500-sample PRM).
    # A sparse matrix sums duplicate entries: keep the shortest of parallel edges.
    lo, hi = np.minimum(e[:, 0], e[:, 1]), np.maximum(e[:, 0], e[:, 1])
    order = np.lexsort((w, hi, lo))
    first = np.ones(len(order), dtype=bool)
    first[1:] = (np.diff(lo[order]) != 0) | (np.diff(hi[order]) != 0)
    keep = order[first]
    e, w = np.stack((lo[keep], hi[keep]), axis=1), w[keep]
    rows, cols = np.concatenate((e[:, 0], e[:, 1])), np.concatenate((e[:, 1], e[:, 0]))
    graph = csr_matrix((np.concatenate((w, w)), (rows, cols)), shape=(m, m))
    dist, pred = dijkstra(graph, directed=True, indices=sources, return_predecessors=True)
    pred = np.where(pred < 0, -1, pred)
    return dist.reshape(len(sources), m), pred.reshape(len(sources), m).astype(np.int64)


def networkx_graph(roadmap: Roadmap):
    """The roadmap as a weighted `networkx.Graph` (the shortest of parallel edges kept)."""
    import networkx as nx

    graph = nx.Graph()
    graph.add_nodes_from(range(roadmap.n_nodes))
    for (a, b), w in zip(roadmap.edges.tolist(), roadmap.lengths_m.tolist(), strict=True):
        if not graph.has_edge(a, b) or graph[a][b]["weight"] > w:
            graph.add_edge(a, b, weight=max(w, 1e-12))
    return graph


def networkx_dijkstra(graph, n_nodes: int, sources: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Dijkstra by networkx from each source on a graph from `networkx_graph`: (distances, predecessors)."""
    import networkx as nx

    dist = np.full((len(sources), n_nodes), np.inf)
    pred = np.full((len(sources), n_nodes), -1, dtype=np.int64)
    for s, src in enumerate(np.asarray(sources).tolist()):
        preds, lengths = nx.dijkstra_predecessor_and_distance(graph, src)
        for node, d in lengths.items():
            dist[s, node] = d
            if preds[node]:
                pred[s, node] = preds[node][0]
    return dist, pred


def path_nodes(pred_row: np.ndarray, target: int) -> list[int]:
    """The node sequence source → target from one row of predecessors ([] when unreachable)."""
    out = [int(target)]
    while pred_row[out[-1]] >= 0:
        out.append(int(pred_row[out[-1]]))
        if len(out) > len(pred_row):
            raise ValueError("the predecessor row has a cycle: not from Dijkstra")
    out.reverse()
    return out


def observation_candidates(
    free: FreeSpace,
    target_m: tuple[float, float],
    *,
    active_radius_m: float,
    radius_fracs: Sequence[float] = (0.45, 0.7),
    n_angles: int = 8,
) -> np.ndarray:
    """Positions (c, 2) from which the target can be read: at `radius_fracs` × S_I's radius around it,
    in the free space, with line of sight. Facing the target then puts it in S_I. Possibly empty."""
    if not active_radius_m > 0:
        raise ValueError(f"active_radius_m must be > 0, got {active_radius_m!r}")
    _check_positive_int("n_angles", n_angles)
    tx, ty = target_m
    angles = np.arange(n_angles) * (2.0 * math.pi / n_angles)
    rings = []
    for i, frac in enumerate(radius_fracs):
        if not 0 < frac <= 1:
            raise ValueError(f"radius_fracs must be in (0, 1], got {list(radius_fracs)!r}")
        a = angles + i * math.pi / n_angles  # stagger the rings
        rings.append(
            np.stack((tx + frac * active_radius_m * np.cos(a), ty + frac * active_radius_m * np.sin(a)), 1)
        )
    cand = np.concatenate(rings)
    ok = free.contains(cand)
    ok[ok] = free.line_of_sight(cand[ok], np.repeat([[tx, ty]], int(ok.sum()), axis=0))
    return cand[ok]
