"""Is every target of a scenario observable from where the agent can go? The reachability check that
`scenario check` and the world generator run (`reachability_report`), on a raster of free space.

Free space is rasterised at `REACHABILITY_CELL_M`, coarser only for worlds beyond `MAX_REACHABILITY_CELLS`
(docs/scenarios.md states the limit), inflated by the agent's radius and flood-filled from the start.
"""

from __future__ import annotations

import math

import numpy as np

from sim.geometry import point_segment_distance, points_in_polygon, segments_hit_edges
from sim.world import Scenario, Workspace

#: The reachability check rasterises free space at 0.1 m, coarser only when that would take more cells
#: than this (a 500 m × 500 m world at 0.1 m); docs/scenarios.md states the limit.
MAX_REACHABILITY_CELLS = 25_000_000
REACHABILITY_CELL_M = 0.1


def reachability_cell_m(workspace: Workspace, cell_m: float = REACHABILITY_CELL_M) -> float:
    """The grid pitch the reachability check uses: `cell_m`, or coarser so the grid has at most
    MAX_REACHABILITY_CELLS cells (rounded up to a whole centimetre)."""
    cells = math.ceil(workspace.width_m / cell_m) * math.ceil(workspace.height_m / cell_m)
    if cells <= MAX_REACHABILITY_CELLS:
        return cell_m
    coarse = math.ceil(100 * math.sqrt(workspace.width_m * workspace.height_m / MAX_REACHABILITY_CELLS))
    while math.ceil(workspace.width_m * 100 / coarse) * math.ceil(workspace.height_m * 100 / coarse) > (
        MAX_REACHABILITY_CELLS
    ):
        coarse += 1
    return coarse / 100


def _free_cells(scenario: Scenario, cell_m: float, nx: int, ny: int) -> np.ndarray:
    """(nx, ny) bools: the cell centre is outside every obstacle and at least the agent's radius from
    every edge. Each edge and polygon is tested only against the cells of its bounding box (grown by
    the radius), so the work is the grid plus the edges' footprints, never grid × edges."""
    ws = scenario.workspace
    r = scenario.agent.radius_m
    free = np.ones((nx, ny), dtype=bool)

    def window(lo_x: float, hi_x: float, lo_y: float, hi_y: float) -> tuple[slice, slice, np.ndarray]:
        i0, i1 = max(0, math.floor(lo_x / cell_m - 0.5)), min(nx, math.ceil(hi_x / cell_m + 0.5))
        j0, j1 = max(0, math.floor(lo_y / cell_m - 0.5)), min(ny, math.ceil(hi_y / cell_m + 0.5))
        gx, gy = np.meshgrid(
            (np.arange(i0, i1) + 0.5) * cell_m, (np.arange(j0, j1) + 0.5) * cell_m, indexing="ij"
        )
        return slice(i0, i1), slice(j0, j1), np.stack([gx.ravel(), gy.ravel()], axis=1)

    a, b = ws.edge_arrays()
    for e in range(len(a)):
        (ax, ay), (bx, by) = a[e], b[e]
        # long edges (the boundary walls) in pieces, so a diagonal wall's box stays thin
        pieces = max(1, math.ceil(math.hypot(bx - ax, by - ay) / max(64 * cell_m, 4 * r)))
        for k in range(pieces):
            p0 = (ax + (bx - ax) * k / pieces, ay + (by - ay) * k / pieces)
            p1 = (ax + (bx - ax) * (k + 1) / pieces, ay + (by - ay) * (k + 1) / pieces)
            sx, sy, pts = window(
                min(p0[0], p1[0]) - r, max(p0[0], p1[0]) + r, min(p0[1], p1[1]) - r, max(p0[1], p1[1]) + r
            )
            if len(pts):
                near = point_segment_distance(pts, a[e : e + 1], b[e : e + 1])[:, 0] < r
                free[sx, sy] &= ~near.reshape(free[sx, sy].shape)
    for poly in ws.polygons():
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        sx, sy, pts = window(lo[0], hi[0], lo[1], hi[1])
        if len(pts):
            free[sx, sy] &= ~points_in_polygon(pts, poly).reshape(free[sx, sy].shape)
    return free


def reachability_report(
    scenario: Scenario, *, active_radius_m: float | None = None, cell_m: float = REACHABILITY_CELL_M
) -> list[str]:
    """Ids of targets that no reachable pose can observe (within the S_I radius, with line of sight).

    Free space is rasterised at `cell_m` (coarser for worlds beyond MAX_REACHABILITY_CELLS, see
    `reachability_cell_m`), inflated by the agent's radius and flood-filled from the start; a target
    counts as observable if some reachable cell centre lies within `active_radius_m` (the fogged S_I
    radius by default, the hardest case) and sees it. The agent can always turn to face it.

    The work is linear in the grid and in the targets: each target looks only at the cells of its own
    disk, nearest first, and stops at the first that sees it.
    """
    from scipy import ndimage

    ws = scenario.workspace
    r_i = (
        active_radius_m
        if active_radius_m is not None
        else min(scenario.sensors.active.radius_m, scenario.sensors.fog_radius_m)
    )
    cell_m = reachability_cell_m(ws, cell_m)
    nx, ny = math.ceil(ws.width_m / cell_m), math.ceil(ws.height_m / cell_m)
    free = _free_cells(scenario, cell_m, nx, ny)
    sx, sy = scenario.start_pose[0], scenario.start_pose[1]
    si, sj = min(int(sx / cell_m), nx - 1), min(int(sy / cell_m), ny - 1)
    reach = np.zeros_like(free)
    if free[si, sj]:
        labels, _ = ndimage.label(free)  # 4-connected, as the flood fill moves
        reach = labels == labels[si, sj]
        del labels
    a, b = ws.edge_arrays()

    # Cell offsets around a target's own cell that can hold a centre within r_i, nearest first.
    k = math.ceil(r_i / cell_m) + 1
    di, dj = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
    order = np.argsort(np.hypot(di, dj).ravel(), kind="stable")
    di, dj = di.ravel()[order], dj.ravel()[order]

    tx = np.array([t.x_m for t in scenario.targets])
    ty = np.array([t.y_m for t in scenario.targets])
    observable = np.zeros(len(tx), dtype=bool)
    for start in range(0, len(tx), 4096):
        x, y = tx[start : start + 4096], ty[start : start + 4096]
        ci = np.floor(x / cell_m).astype(np.int64)[:, None] + di[None, :]
        cj = np.floor(y / cell_m).astype(np.int64)[:, None] + dj[None, :]
        inside = (ci >= 0) & (ci < nx) & (cj >= 0) & (cj < ny)
        ci, cj = np.where(inside, ci, 0), np.where(inside, cj, 0)
        px, py = (ci + 0.5) * cell_m, (cj + 0.5) * cell_m
        cand = inside & reach[ci, cj] & (np.hypot(px - x[:, None], py - y[:, None]) <= r_i)
        seen = np.zeros(len(x), dtype=bool)
        last = np.where(cand.any(axis=1), cand.shape[1] - 1 - np.argmax(cand[:, ::-1], axis=1), -1)
        for col in range(cand.shape[1]):
            if not (~seen & (last >= col)).any():
                break
            rows = np.flatnonzero(cand[:, col] & ~seen)
            if len(rows) == 0:
                continue
            p = np.stack([px[rows, col], py[rows, col]], axis=1)
            q = np.stack([x[rows], y[rows]], axis=1)
            seen[rows[~segments_hit_edges(p, q, a, b).any(axis=1)]] = True
        observable[start : start + 4096] = seen
    return [t.id for t, ok in zip(scenario.targets, observable, strict=True) if not ok]
