"""Compiled per-step sensing kernels (numba).

The reference implementations are the numpy functions in `sim.geometry`; the tests check these kernels
against them. They exist because one step with 100 depth rays must cost well under 100 µs: in numpy the
ray fan alone costs ~30 µs of per-call overhead even against five edges. Every kernel culls edges by
their bounding box first, so a step's cost grows linearly with the number of edges and targets with a
small constant, and only the nearby edges get the exact tests.

Edge sets are passed as separate contiguous float64 arrays `ax, ay, bx, by` (end points).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from sim.geometry import TAU, wrap_angle

# `sim.geometry.wrap_angle` compiled from its own source: a kernel cannot call a Python function, and one
# source keeps the compiled and the Python wrap the same to the bit (tests/sim/test_kernels.py).
wrap_angle_jit = numba.njit(cache=True, nogil=True)(wrap_angle)


@numba.njit(cache=True, nogil=True)
def _bbox_gap2(ox, oy, x0, y0, x1, y1):  # pragma: no cover - compiled
    """Squared distance from o to the bounding box of the edge (x0, y0)–(x1, y1): the cheap cull."""
    gap_x = max(min(x0, x1) - ox, 0.0, ox - max(x0, x1))
    gap_y = max(min(y0, y1) - oy, 0.0, oy - max(y0, y1))
    return gap_x * gap_x + gap_y * gap_y


@numba.njit(cache=True, nogil=True)
def _segment_hits_edge(px, py, qx, qy, ax, ay, bx, by):  # pragma: no cover - compiled
    # Same predicate as sim.geometry.segments_hit_edges: closed segments, touching counts.
    ex = bx - ax
    ey = by - ay
    sx = qx - px
    sy = qy - py
    d1 = ex * (py - ay) - ey * (px - ax)
    d2 = ex * (qy - ay) - ey * (qx - ax)
    d3 = sx * (ay - py) - sy * (ax - px)
    d4 = sx * (by - py) - sy * (bx - px)
    if d1 == 0.0 and d2 == 0.0 and d3 == 0.0 and d4 == 0.0:
        lo_x = max(min(px, qx), min(ax, bx))
        hi_x = min(max(px, qx), max(ax, bx))
        lo_y = max(min(py, qy), min(ay, by))
        hi_y = min(max(py, qy), max(ay, by))
        return lo_x <= hi_x and lo_y <= hi_y
    return d1 * d2 <= 0.0 and d3 * d4 <= 0.0


@numba.njit(cache=True, nogil=True)
def line_of_sight(ox, oy, px, py, ax, ay, bx, by):  # pragma: no cover - compiled
    """True when the segment o→p meets no edge (the end points are assumed outside every obstacle)."""
    min_x = min(ox, px)
    max_x = max(ox, px)
    min_y = min(oy, py)
    max_y = max(oy, py)
    for e in range(ax.shape[0]):
        if max(ax[e], bx[e]) < min_x or min(ax[e], bx[e]) > max_x:
            continue
        if max(ay[e], by[e]) < min_y or min(ay[e], by[e]) > max_y:
            continue
        if _segment_hits_edge(ox, oy, px, py, ax[e], ay[e], bx[e], by[e]):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def depth_scan(ox, oy, angles, step_rad, max_range_m, ax, ay, bx, by, out):  # pragma: no cover
    """Ranges along rays `angles` (evenly spaced by `step_rad`, starting at angles[0]) into `out`.

    Matches sim.geometry.cast_rays. Each edge near enough to matter is tested only against the rays
    inside the angle it subtends from the origin (plus one on each side, then the exact test decides).
    """
    n = angles.shape[0]
    for j in range(n):
        out[j] = max_range_m
    if n == 0:
        return
    cos_a = np.cos(angles)
    sin_a = np.sin(angles)
    start = angles[0]
    r2 = max_range_m * max_range_m
    for e in range(ax.shape[0]):
        x0 = ax[e]
        y0 = ay[e]
        x1 = bx[e]
        y1 = by[e]
        if _bbox_gap2(ox, oy, x0, y0, x1, y1) > r2:
            continue
        rx = x0 - ox
        ry = y0 - oy
        ex = x1 - x0
        ey = y1 - y0
        if n == 1 or step_rad <= 0.0:
            j_ranges = ((0, n - 1), (0, -1), (0, -1))
        else:
            alpha_a = (math.atan2(ry, rx) - start) % TAU
            alpha_b = (math.atan2(y1 - oy, x1 - ox) - start) % TAU
            delta = alpha_b - alpha_a
            if delta > math.pi:
                delta -= TAU
            elif delta < -math.pi:
                delta += TAU
            lo = alpha_a + min(delta, 0.0)
            hi = lo + abs(delta)
            j_ranges = (
                (math.ceil(lo / step_rad) - 1, math.floor(hi / step_rad) + 1),
                (math.ceil((lo + TAU) / step_rad) - 1, math.floor((hi + TAU) / step_rad) + 1),
                (math.ceil((lo - TAU) / step_rad) - 1, math.floor((hi - TAU) / step_rad) + 1),
            )
        t_num = rx * ey - ry * ex
        for j_lo, j_hi in j_ranges:
            for j in range(max(j_lo, 0), min(j_hi, n - 1) + 1):
                dx = cos_a[j]
                dy = sin_a[j]
                denom = dx * ey - dy * ex
                if denom == 0.0:
                    continue
                t = t_num / denom
                if t < 0.0 or t >= out[j]:
                    continue
                u = (rx * dy - ry * dx) / denom
                if u < 0.0 or u > 1.0:
                    continue
                out[j] = t


@numba.njit(cache=True, nogil=True)
def sense_targets(
    ox, oy, heading_rad, r_p, half_p, r_i, half_i, tx, ty, ax, ay, bx, by, in_p, in_i, range_m, bearing
):  # pragma: no cover - compiled
    """Mark the targets inside S_P and S_I with line of sight; fill range and body-frame bearing.

    Returns the number of targets in S_P. A target in S_I but outside S_P (possible in a custom sensor
    layout) is still marked in `in_i`.
    """
    count = 0
    r_max = max(r_p, r_i)
    r_max2 = r_max * r_max
    for k in range(tx.shape[0]):
        in_p[k] = False
        in_i[k] = False
        dx = tx[k] - ox
        dy = ty[k] - oy
        d2 = dx * dx + dy * dy
        if d2 > r_max2:
            continue
        dist = math.sqrt(d2)
        rel = wrap_angle_jit(math.atan2(dy, dx) - heading_rad)
        off = abs(rel)
        pass_p = d2 <= r_p * r_p and (off <= half_p or d2 == 0.0)
        pass_i = d2 <= r_i * r_i and (off <= half_i or d2 == 0.0)
        if not (pass_p or pass_i):
            continue
        if not line_of_sight(ox, oy, tx[k], ty[k], ax, ay, bx, by):
            continue
        in_p[k] = pass_p
        in_i[k] = pass_i
        range_m[k] = dist
        bearing[k] = rel
        if pass_p:
            count += 1
    return count


@numba.njit(cache=True, nogil=True)
def nearest_edge_distance(ox, oy, cutoff_m, ax, ay, bx, by):  # pragma: no cover - compiled
    """Distance from o to the nearest edge, or `cutoff_m` if none is nearer (edges culled by bbox)."""
    best = cutoff_m
    for e in range(ax.shape[0]):
        x0 = ax[e]
        y0 = ay[e]
        x1 = bx[e]
        y1 = by[e]
        if _bbox_gap2(ox, oy, x0, y0, x1, y1) >= best * best:
            continue
        ex = x1 - x0
        ey = y1 - y0
        length2 = ex * ex + ey * ey
        t = 0.0
        if length2 > 0.0:
            t = min(max(((ox - x0) * ex + (oy - y0) * ey) / length2, 0.0), 1.0)
        cx = x0 + t * ex - ox
        cy = y0 + t * ey - oy
        d = math.sqrt(cx * cx + cy * cy)
        if d < best:
            best = d
    return best
