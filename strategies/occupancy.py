"""The occupancy grid frontier exploration plans on (Yamauchi 1997), built from the depth rays.

`OccupancyGrid` holds the map in the frame of the poses it is given and answers one question: the
nearest frontier goal by path cost, with the path there (`nearest_frontier`). Frontier exploration
(`strategies.frontier`) and the exploring planners (`strategies.planning.planner`) plan on it.

What is chosen where Yamauchi leaves things open (or where this setting differs):

- **Map.** A fixed square grid (`side_m`, `cell_m`) centred on `origin_m` (the agent's first pose), in
  the frame of `obs.pose` — the world frame, or the odometry frame under fog; the grid never needs the
  workspace size. Yamauchi's evidence grid accumulates sonar evidence; the depth rays here are exact, so
  a cell has three states: unknown until a ray passes through it (free) or ends in it (occupied). Each
  ray walks the cells it crosses (Amanatides & Woo); a hit on a cell edge belongs to the far cell; a
  reading at S_P's radius is no hit. Occupied wins over free and is never cleared (odometry is exact in
  every shipped scenario; under drift, walls would smear and could close doors — not handled). The
  cells under the body are free.
- **Inflation.** Each newly occupied cell stamps two discs, kept incrementally: *lethal* (the body radius
  plus half a cell for the discretisation) and *margin* (that plus `clearance_m`).
- **Frontier.** Yamauchi keeps frontier regions larger than the robot. Here a frontier cell is a free
  cell with an unknown 4-neighbour, and a cell is a goal only if it is also outside the lethal zone (the
  body fits there) and not banned; gaps left in a wall by grazing rays thus never become goals, and no
  region labelling is needed. Goals in the margin band are taken only when no goal clear of it is left
  (a narrow way out of a pocket may be seen from afar only in the margin band).
  The goal is the frontier cell itself, not a region's centroid.
- **Nearest.** Dijkstra (8-connected) over free cells from the agent's cell: "nearest" is by weighted
  path cost — a cell costs 1 (√2 diagonally), `margin_cost` times that in the margin, `lethal_cost` in
  the lethal zone (so an agent pressed against a wall can still plan its way out, and gaps narrower than
  the body are tried only when nothing else is left). Unknown cells are not traversed. The search stops
  at the first goal popped; with `turn_cost_m_per_rad` > 0 it goes on until no goal can beat the best
  path cost plus the turn to face the goal, priced as a distance. Goals nearer than `min_goal_m` are
  taken only when no farther one exists.

Cost: the ray walk and Dijkstra are numba kernels — a clear scan crosses several thousand cells, too many for
per-call numpy — and Dijkstra usually stops after a few hundred cells (a few thousand in the clear).
"""

from __future__ import annotations

import heapq
import math

import numba
import numpy as np

from sim.kernels import wrap_angle_jit

UNKNOWN, FREE, OCCUPIED = 0, 1, 2


# ------------------------------------------------------------------------------------------------
# Compiled kernels on the flat grid (row = y, column = x; index = row · n + column).


@numba.njit(cache=True, nogil=True)
def _scan(
    state, lethal, margin, n, border, gx, gy, theta, angles, depth, max_range, body, lethal_disc, margin_disc
):  # pragma: no cover - compiled
    """Mark one depth scan (lengths in cells, (gx, gy) the agent); returns the count of new occupied cells.

    Each ray walks the cells it crosses (Amanatides & Woo): every cell entered before the ray's end is
    free, the cell the end lies in is occupied when the ray hit something.
    """
    new = 0
    i = math.floor(gy)
    j = math.floor(gx)
    if i < border or i >= n - border or j < border or j >= n - border:
        return 0
    c0 = i * n + j
    for o in body:
        if state[c0 + o] == 0:
            state[c0 + o] = 1
    for r in range(angles.shape[0]):
        a = theta + angles[r]
        ca = math.cos(a)
        sa = math.sin(a)
        hit = depth[r] < max_range - 1e-6
        end = depth[r] + 1e-3 if hit else depth[r]  # a hit on a cell edge belongs to the far cell
        i = math.floor(gy)
        j = math.floor(gx)
        step_j = 1 if ca > 0.0 else -1
        step_i = 1 if sa > 0.0 else -1
        t_dx = abs(1.0 / ca) if ca != 0.0 else math.inf
        t_dy = abs(1.0 / sa) if sa != 0.0 else math.inf
        t_x = ((j + 1 - gx) if ca > 0.0 else (gx - j)) * t_dx if ca != 0.0 else math.inf
        t_y = ((i + 1 - gy) if sa > 0.0 else (gy - i)) * t_dy if sa != 0.0 else math.inf
        while border <= i < n - border and border <= j < n - border:
            c = i * n + j
            if min(t_x, t_y) >= end:  # the ray ends in this cell
                if hit and state[c] != 2:
                    state[c] = 2
                    new += 1
                    for o in lethal_disc:
                        lethal[c + o] = True
                    for o in margin_disc:
                        margin[c + o] = True
                elif not hit and state[c] == 0:
                    state[c] = 1
                break
            if state[c] == 0:
                state[c] = 1
            if t_x < t_y:
                j += step_j
                t_x += t_dx
            else:
                i += step_i
                t_y += t_dy
    return new


@numba.njit(cache=True, nogil=True)
def _goal_tier(state, lethal, margin, banned, n, c):  # pragma: no cover - compiled
    """0: not a goal; 1: a frontier cell clear of the margin; 2: a frontier cell in the margin band."""
    if state[c] != 1 or lethal[c] or banned[c]:
        return 0
    if state[c - 1] == 0 or state[c + 1] == 0 or state[c - n] == 0 or state[c + n] == 0:
        return 2 if margin[c] else 1
    return 0


@numba.njit(cache=True, nogil=True)
def _nearest_goal(
    state,
    lethal,
    margin,
    banned,
    n,
    start,
    heading,
    min_cost,
    turn_cost,
    margin_cost,
    lethal_cost,
    dist,
    pred,
    stamp,
    mark,
):  # pragma: no cover - compiled
    """Dijkstra from `start` over free cells: the clear goal cell of least path cost ≥ `min_cost` plus
    `turn_cost` per radian between `heading` and the goal's bearing; else the nearest clear goal; else
    the nearest goal in the margin band; −1 when there is none."""
    offsets = (1, -1, n, -n, n + 1, n - 1, -n + 1, -n - 1)
    steps = (1.0, 1.0, 1.0, 1.0, math.sqrt(2.0), math.sqrt(2.0), math.sqrt(2.0), math.sqrt(2.0))
    si = start // n
    sj = start % n
    near = -1
    tight = -1
    best = -1
    best_score = math.inf
    stamp[start] = mark
    dist[start] = 0.0
    pred[start] = -1
    heap = [(0.0, start)]
    while len(heap) > 0:
        d, c = heapq.heappop(heap)
        if d > dist[c]:
            continue
        if d >= best_score:  # no goal popped from here on can score better
            break
        tier = _goal_tier(state, lethal, margin, banned, n, c)
        if tier == 1:
            if d >= min_cost:
                score = d
                if turn_cost > 0.0:
                    turn = math.atan2(c // n - si, c % n - sj) - heading
                    score += turn_cost * abs(wrap_angle_jit(turn))
                if score < best_score:
                    best_score = score
                    best = c
            elif near < 0:
                near = c
        elif tier == 2 and tight < 0:
            tight = c
        for q in range(8):
            nb = c + offsets[q]
            if state[nb] != 1:
                continue
            factor = lethal_cost if lethal[nb] else (margin_cost if margin[nb] else 1.0)
            nd = d + steps[q] * factor
            if stamp[nb] != mark or nd < dist[nb]:
                stamp[nb] = mark
                dist[nb] = nd
                pred[nb] = c
                heapq.heappush(heap, (nd, nb))
    if best >= 0:
        return best
    return near if near >= 0 else tight


@numba.njit(cache=True, nogil=True)
def _trace(pred, goal, n, x0, y0, cell):  # pragma: no cover - compiled
    """The path to `goal` as cell centres (x, y), start first, and its length; (x0, y0): the grid's corner."""
    count = 0
    c = goal
    while c >= 0:
        count += 1
        c = pred[c]
    out = np.empty((count, 2))
    c = goal
    for k in range(count - 1, -1, -1):
        out[k, 0] = x0 + (c % n + 0.5) * cell
        out[k, 1] = y0 + (c // n + 0.5) * cell
        c = pred[c]
    length = 0.0
    for k in range(1, count):
        length += math.hypot(out[k, 0] - out[k - 1, 0], out[k, 1] - out[k - 1, 1])
    return out, length


def _disc_offsets(radius_cells: float, n: int) -> np.ndarray:
    r = math.floor(radius_cells)
    di, dj = np.mgrid[-r : r + 1, -r : r + 1]
    keep = di**2 + dj**2 <= radius_cells**2 + 1e-9
    return (di[keep] * n + dj[keep]).astype(np.int64)


def _disc_structure(radius_cells: float) -> np.ndarray:
    r = math.floor(radius_cells)
    di, dj = np.mgrid[-r : r + 1, -r : r + 1]
    return di**2 + dj**2 <= radius_cells**2 + 1e-9


# ------------------------------------------------------------------------------------------------


class OccupancyGrid:
    """A three-state grid (unknown / free / occupied) with incremental inflation and frontier search.

    Coordinates are in the frame of the poses it is given; `origin_m` (the first pose) is the centre.
    Arrays are flat (index = row · n + column, row along y); `states()` gives the 2-D view.
    """

    def __init__(
        self,
        *,
        cell_m: float,
        side_m: float,
        body_radius_m: float,
        clearance_m: float,
        origin_m: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        self.cell_m = float(cell_m)
        self.n = n = math.ceil(side_m / cell_m)
        self.origin_m = (float(origin_m[0]), float(origin_m[1]))
        self.lethal_radius_cells = body_radius_m / cell_m + 0.5
        self.margin_radius_cells = self.lethal_radius_cells + clearance_m / cell_m
        # No free cell within the border, so a neighbour or a stamped disc never leaves the array.
        self.border = math.ceil(self.margin_radius_cells) + 2
        self.state = np.zeros(n * n, dtype=np.int8)
        self.lethal = np.zeros(n * n, dtype=np.bool_)
        self.margin = np.zeros(n * n, dtype=np.bool_)
        self.banned = np.zeros(n * n, dtype=np.bool_)
        self._body = _disc_offsets(body_radius_m / cell_m, n)
        self._lethal_disc = _disc_offsets(self.lethal_radius_cells, n)
        self._margin_disc = _disc_offsets(self.margin_radius_cells, n)
        self._dist = np.zeros(n * n)
        self._pred = np.zeros(n * n, dtype=np.int64)
        self._stamp = np.zeros(n * n, dtype=np.int32)
        self._mark = 0

    # coordinates ----------------------------------------------------------------------------
    def _continuous(self, x_m: float, y_m: float) -> tuple[float, float]:
        half = 0.5 * self.n
        return (x_m - self.origin_m[0]) / self.cell_m + half, (y_m - self.origin_m[1]) / self.cell_m + half

    def cell_of(self, x_m: float, y_m: float) -> int:
        """Flat index of the cell containing (x, y), or −1 outside the usable grid."""
        gx, gy = self._continuous(x_m, y_m)
        i, j = math.floor(gy), math.floor(gx)
        b, n = self.border, self.n
        return i * n + j if b <= i < n - b and b <= j < n - b else -1

    def centre_of(self, cells: np.ndarray | int) -> np.ndarray:
        """(x, y) of cell centres, shape (..., 2)."""
        i, j = np.divmod(np.asarray(cells), self.n)
        half = 0.5 * self.n
        return np.stack(
            (
                (j + 0.5 - half) * self.cell_m + self.origin_m[0],
                (i + 0.5 - half) * self.cell_m + self.origin_m[1],
            ),
            axis=-1,
        )

    def states(self) -> np.ndarray:
        return self.state.reshape(self.n, self.n)

    # map update -----------------------------------------------------------------------------
    def scan(
        self,
        pose: tuple[float, float, float],
        angles_rad: np.ndarray,
        depth_m: np.ndarray,
        max_range_m: float,
    ) -> int:
        """Mark the depth rays taken at `pose` (body-frame `angles_rad`); returns new occupied cells."""
        gx, gy = self._continuous(pose[0], pose[1])
        inv = 1.0 / self.cell_m
        return _scan(
            self.state,
            self.lethal,
            self.margin,
            self.n,
            self.border,
            gx,
            gy,
            float(pose[2]),
            angles_rad,
            np.asarray(depth_m, dtype=float) * inv,
            max_range_m * inv,
            self._body,
            self._lethal_disc,
            self._margin_disc,
        )

    def set_states(self, states: np.ndarray) -> None:
        """Replace the map by a hand-made (n, n) array of states; inflation is recomputed (scipy)."""
        states = np.asarray(states, dtype=np.int8)
        if states.shape != (self.n, self.n):
            raise ValueError(f"states must have shape {(self.n, self.n)}, got {states.shape}")
        b = self.border
        inner = np.zeros_like(states, dtype=bool)
        inner[b:-b, b:-b] = True
        if np.any(states[~inner] != UNKNOWN):
            raise ValueError(f"cells within {b} of the grid's edge must stay unknown")
        self.state[:] = states.ravel()
        self.lethal[:], self.margin[:] = self.inflation()

    def inflation(self) -> tuple[np.ndarray, np.ndarray]:
        """Lethal and margin masks recomputed from the occupied cells (the reference for the increments)."""
        from scipy.ndimage import binary_dilation

        occupied = self.states() == OCCUPIED
        lethal = binary_dilation(occupied, structure=_disc_structure(self.lethal_radius_cells))
        margin = binary_dilation(occupied, structure=_disc_structure(self.margin_radius_cells))
        return lethal.ravel(), margin.ravel()

    def ban(self, x_m: float, y_m: float, radius_m: float) -> None:
        c = self.cell_of(x_m, y_m)
        if c >= 0:
            disc = _disc_offsets(radius_m / self.cell_m, self.n)
            self.banned[np.clip(c + disc, 0, self.n * self.n - 1)] = True

    # frontiers ------------------------------------------------------------------------------
    def frontier_mask(self, *, margin_too: bool = False) -> np.ndarray:
        """(n, n) goal cells: free, not banned, with an unknown 4-neighbour, and outside the margin
        (`margin_too`: or in the margin band, but outside the lethal zone)."""
        s = self.states()
        unknown = s == UNKNOWN
        touches = np.zeros_like(unknown)
        touches[1:, :] |= unknown[:-1, :]
        touches[:-1, :] |= unknown[1:, :]
        touches[:, 1:] |= unknown[:, :-1]
        touches[:, :-1] |= unknown[:, 1:]
        n = self.n
        keep = self.lethal if margin_too else self.margin
        return (s == FREE) & ~keep.reshape(n, n) & ~self.banned.reshape(n, n) & touches

    def is_goal(self, cell: int) -> bool:
        """Whether `cell` is a goal cell (in the margin band or not)."""
        return _goal_tier(self.state, self.lethal, self.margin, self.banned, self.n, cell) > 0

    def nearest_frontier(
        self,
        x_m: float,
        y_m: float,
        *,
        min_goal_m: float,
        margin_cost: float,
        lethal_cost: float,
        heading_rad: float = 0.0,
        turn_cost_m_per_rad: float = 0.0,
    ) -> tuple[int, np.ndarray, float] | None:
        """The nearest goal cell from (x, y) by path cost: (goal cell, (m, 2) path of cell centres from the
        agent's cell, path length in metres); None when no goal is reachable."""
        start = self.cell_of(x_m, y_m)
        if start < 0:
            return None
        self._mark += 1
        goal = _nearest_goal(
            self.state,
            self.lethal,
            self.margin,
            self.banned,
            self.n,
            start,
            heading_rad,
            min_goal_m / self.cell_m,
            turn_cost_m_per_rad / self.cell_m,
            margin_cost,
            lethal_cost,
            self._dist,
            self._pred,
            self._stamp,
            self._mark,
        )
        if goal < 0:
            return None
        half = 0.5 * self.n * self.cell_m
        path, length_m = _trace(
            self._pred, goal, self.n, self.origin_m[0] - half, self.origin_m[1] - half, self.cell_m
        )
        return int(goal), path, length_m
