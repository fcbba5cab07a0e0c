"""SoftmaxMoney: the agent that behaves as the money IRL's generative model says (its recovery agent).

At each decision point — the first step after its last visit ended at which a detected target is still
unclassified — it draws one candidate (target j, k features to read) of `strategies.fit.money.candidates`
with probability ∝ exp((ω_B ΔB − ω_D ΔD − ω_J ΔJ) / τ), then carries it out through the normal Strategy
interface:

| phase | what it does |
|---|---|
| decide | the softmax draw above, from what it has seen (targets detected from step 1 on: step 0's |
|        | observation is not in the event log, so the fit could not see those detections) |
| go | drives to a cell within `reach_m` of j with line of sight, on a 0.2 m grid (Dijkstra); the grid holds |
|    | the obstacle map in known-map mode, else the obstacle points its depth rays have hit so far; |
|    | inside a wall's inflation, first straight out to the cell that starts the shortest way (`_escape`) |
| give up | no way known from anywhere it can drive to straight, 4 s driving without moving 0.1 m, or no |
|         | goal cell j is in S_I from: j is set aside until an explore leg ends or j is in view again |
| read | faces j and observes its next feature once per step, standing still, until k are read |
| classify | states argmax_y P(y | revealed); k = 0 classifies at once, without moving |
| explore | with nothing to decide: drives to a random reachable cell, turns a full circle there, repeats; |
|         | inside a wall's inflation (pressed against it), first to the nearest cell clear of it |

It commits to a choice until the target is classified or given up (a false alarm next to a wall, a target
behind a wall with no way known round it); it never reads more than the budget left (J ≤ R),
since the choice set stops at R − J. Under fog its pose is odometry, which is the frame it plans in.
Parameters: ω_B per bit, ω_D per metre, ω_J per feature, τ the temperature; only ω/τ shapes behaviour.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from sim.geometry import point_segment_distance, points_in_polygon, segments_blocked, wrap_angle
from sim.interface import Action, Classify, Observation, Observe, TaskInfo
from strategies.fit.money import CandidateModel, candidates, choice_probabilities, information_table
from strategies.params import params_to_dict


@dataclass(frozen=True)
class SoftmaxMoneyParams:
    omega_B: float = 20.0  # per bit of information value
    omega_D: float = 0.5  # per metre travelled
    omega_J: float = 2.0  # per feature bought
    temperature: float = 1.0
    reach_m: float = CandidateModel.reach_m  # read from within this distance (the model's ΔD uses it)
    speed_frac: float = 0.9  # of the body's maximum speed

    def __post_init__(self) -> None:
        for name in ("omega_B", "omega_D", "omega_J"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"SoftmaxMoneyParams.{name} must be finite, got {getattr(self, name)!r}")
        if not (math.isfinite(self.temperature) and self.temperature > 0):
            raise ValueError(f"SoftmaxMoneyParams.temperature must be > 0, got {self.temperature!r}")
        if not (math.isfinite(self.reach_m) and self.reach_m >= 0.2):
            raise ValueError(f"SoftmaxMoneyParams.reach_m must be >= 0.2, got {self.reach_m!r}")
        if not 0 < self.speed_frac <= 1:
            raise ValueError(f"SoftmaxMoneyParams.speed_frac must be in (0, 1], got {self.speed_frac!r}")

    @property
    def beta(self) -> tuple[float, float, float]:
        """What the choices identify: ω / τ."""
        t = self.temperature
        return (self.omega_B / t, self.omega_D / t, self.omega_J / t)


ESCAPE_M = 1.0  # how far a straight escape from a wall's inflation may go
ESCAPE_TRIES = 24  # candidate escape cells checked for a clear straight line, best first
STALL_STEPS = 40  # 4 s going without moving 0.1 m: whatever it presses against, it is not getting there
BAN_ROUNDS = 2  # goal areas given up (target not in S_I from there) before the target is set aside

_NEIGHBOURS = ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1))


class _Grid:
    """A 2D grid of free/blocked cells with shortest-path distances to a goal set (8-connected).

    A cell is blocked when its centre lies within `inflate_m` of an obstacle (the body's radius plus a
    margin): paths keep the body that margin off the walls. What was hit is also kept on a fine raster
    (`fine_m`), for the one question the inflation answers too coarsely: can the body itself move
    straight from here to there (`line_clear`)?"""

    def __init__(
        self,
        x0: float,
        y0: float,
        width_m: float,
        height_m: float,
        cell_m: float,
        inflate_m: float,
        tight_m: float | None = None,
    ):
        self.x0, self.y0, self.cell = x0, y0, cell_m
        self.nx = max(1, math.ceil(width_m / cell_m))
        self.ny = max(1, math.ceil(height_m / cell_m))
        self.inflate = inflate_m
        ix, iy = np.meshgrid(np.arange(self.nx), np.arange(self.ny))
        self.centres = np.column_stack([(ix.ravel() + 0.5) * cell_m + x0, (iy.ravel() + 0.5) * cell_m + y0])
        self.blocked = np.zeros(self.nx * self.ny, dtype=bool)
        # With `tight_m` (the body's radius: no margin), a second grid for where the margin closes a way
        # the body fits through (`SoftmaxMoney._explore`); None when not asked for.
        self.tight_m = tight_m
        self.tight = None if tight_m is None else np.zeros(self.nx * self.ny, dtype=bool)
        self._flat = np.arange(self.nx * self.ny).reshape(self.ny, self.nx)
        self.fine_m = cell_m / 4
        self.hit = np.zeros((self.ny * 4, self.nx * 4), dtype=bool)  # fine cells holding an obstacle point

    def _mark_hits(self, points: np.ndarray) -> None:
        jx = np.floor((points[:, 0] - self.x0) / self.fine_m).astype(int)
        jy = np.floor((points[:, 1] - self.y0) / self.fine_m).astype(int)
        ok = (jx >= 0) & (jx < self.hit.shape[1]) & (jy >= 0) & (jy < self.hit.shape[0])
        self.hit[jy[ok], jx[ok]] = True

    def line_clear(self, p: np.ndarray, q: np.ndarray, radius_m: float) -> bool:
        """Whether a disc of `radius_m` moved straight from p to q stays off everything hit so far (to
        the fine raster's resolution: hits are taken at their fine cell's centre)."""
        f = self.fine_m
        lo = (np.minimum(p, q) - radius_m - (self.x0, self.y0)) / f
        hi = (np.maximum(p, q) + radius_m - (self.x0, self.y0)) / f
        x0, y0 = max(0, int(lo[0])), max(0, int(lo[1]))
        x1, y1 = min(self.hit.shape[1], int(hi[0]) + 1), min(self.hit.shape[0], int(hi[1]) + 1)
        return _line_clear(
            self.hit,
            self.x0,
            self.y0,
            f,
            float(p[0]),
            float(p[1]),
            float(q[0]),
            float(q[1]),
            radius_m,
            x0,
            y0,
            x1,
            y1,
        )

    def cell_of(self, x: float, y: float) -> int:
        ix = min(self.nx - 1, max(0, int((x - self.x0) / self.cell)))
        iy = min(self.ny - 1, max(0, int((y - self.y0) / self.cell)))
        return iy * self.nx + ix

    def block_polygons(self, polygons: tuple, boundary: tuple | None) -> None:
        for vertices in (*polygons, *(() if boundary is None else (boundary,))):
            v = np.asarray(vertices, dtype=float)
            for a, b in zip(v, np.roll(v, -1, axis=0), strict=True):  # the edges, on the fine raster
                n = max(2, math.ceil(math.dist(a, b) / (0.5 * self.fine_m)) + 1)
                self._mark_hits(a + np.linspace(0.0, 1.0, n)[:, None] * (b - a))
        grids = [(self.blocked, self.inflate)] + ([] if self.tight is None else [(self.tight, self.tight_m)])
        for vertices in polygons:
            v = np.asarray(vertices, dtype=float)
            gap = point_segment_distance(self.centres, v, np.roll(v, -1, axis=0)).min(axis=1)
            inside = points_in_polygon(self.centres, v)
            for blocked, inflate in grids:
                blocked |= (gap <= inflate) | inside
        if boundary is not None:
            v = np.asarray(boundary, dtype=float)
            inside = points_in_polygon(self.centres, v)
            gap = point_segment_distance(self.centres, v, np.roll(v, -1, axis=0)).min(axis=1)
            for blocked, inflate in grids:
                blocked |= ~inside | (gap <= inflate)

    def block_points(self, points: np.ndarray) -> None:
        """Block the cells whose centre lies within the inflation radius of these obstacle points. (It
        used to block every cell whose centre was within inflation + half a cell of the centre of the
        point's cell: up to inflation + 0.24 m from the point, which closed lab-3's 0.78 m passage to
        its 0.3 m wide robot and pinned it there.)"""
        if len(points) == 0:
            return
        r = math.ceil(max(self.inflate, self.tight_m or 0.0) / self.cell) + 1
        tight = (self.tight_m**2, self.tight) if self.tight is not None else (-1.0, self.blocked)
        _block_near(
            points,
            self.x0,
            self.y0,
            self.cell,
            self.nx,
            self.ny,
            r,
            self.inflate**2,
            self.blocked,
            *tight,
            self.hit,
            self.fine_m,
        )

    def distances(
        self, goals: np.ndarray, here: int, margin_m: float = 3.0, blocked: np.ndarray | None = None
    ) -> np.ndarray:
        """Path length from every cell to the nearest goal cell (inf where unreachable), searched in the
        window spanning `here` and the goals plus `margin_m` (a big grid costs nothing where no one goes);
        on `blocked` (default: the inflated grid)."""
        n = self.nx * self.ny
        free = ~(self.blocked if blocked is None else blocked)
        free[here] = True  # the agent's own cell, even if inflation covers it
        goals = goals[free[goals]]
        dist = np.full(n, np.inf)
        if len(goals) == 0:
            return dist
        m = self.nx + self.ny if math.isinf(margin_m) else math.ceil(margin_m / self.cell)
        cols = np.append(goals % self.nx, here % self.nx)
        rows = np.append(goals // self.nx, here // self.nx)
        x0, x1 = max(0, cols.min() - m), min(self.nx, cols.max() + m + 1)
        y0, y1 = max(0, rows.min() - m), min(self.ny, rows.max() + m + 1)
        window = self._flat[y0:y1, x0:x1]
        h, w = window.shape
        local = np.arange(h * w).reshape(h, w)
        ok = free[window]
        src, dst, weight = [], [], []
        for dx, dy in _NEIGHBOURS:
            a = (slice(max(0, -dy), h - max(0, dy)), slice(max(0, -dx), w - max(0, dx)))
            b = (slice(max(0, dy), h - max(0, -dy)), slice(max(0, dx), w - max(0, -dx)))
            keep = ok[a] & ok[b]
            src.append(local[a][keep])
            dst.append(local[b][keep])
            weight.append(np.full(int(keep.sum()), self.cell * math.hypot(dx, dy)))
        graph = coo_matrix(
            (np.concatenate(weight), (np.concatenate(src), np.concatenate(dst))), shape=(h * w, h * w)
        ).tocsr()
        starts = (goals // self.nx - y0) * w + (goals % self.nx - x0)
        dist[window.ravel()] = dijkstra(graph, indices=starts, min_only=True)
        return dist

    def waypoint(
        self,
        here: int,
        dist: np.ndarray,
        pos: np.ndarray,
        radius_m: float,
        lookahead: int = 4,
        blocked: np.ndarray | None = None,
    ) -> tuple[np.ndarray | None, bool]:
        """A point a few cells down the distance field from `here` (None if `here` cannot reach a goal),
        and whether the way ahead now crosses a cell blocked since the field was computed. The point is
        the farthest of those cells the body (`radius_m`, at `pos`) reaches in a straight line without
        touching anything hit (`line_clear`) with `radius_m` of clearance, else the next cell: steering at
        a point four cells on cuts the path's corners, and with the inflation exact (0.1 m beyond the
        body) a cut corner is a collision."""
        if not math.isfinite(dist[here]):  # inside an obstacle's inflation: back out to a reachable cell
            finite = np.flatnonzero(np.isfinite(dist))
            if len(finite) == 0:
                return None, True
            gap = np.hypot(*(self.centres[finite] - self.centres[here]).T)
            return (self.centres[finite[int(np.argmin(gap))]] if gap.min() <= 1.0 else None), True
        cells = [here]
        shut = False
        for _ in range(lookahead):
            cell = cells[-1]
            iy, ix = divmod(cell, self.nx)
            best = cell
            for dx, dy in _NEIGHBOURS:
                jx, jy = ix + dx, iy + dy
                if 0 <= jx < self.nx and 0 <= jy < self.ny and dist[jy * self.nx + jx] < dist[best]:
                    best = jy * self.nx + jx
            if best == cell:
                break
            if (self.blocked if blocked is None else blocked)[best]:
                shut = True
                break
            cells.append(best)
        for cell in cells[:1:-1]:  # the farthest first; the next cell is the fallback
            if self.line_clear(pos, self.centres[cell], radius_m):
                return self.centres[cell], shut
        return self.centres[cells[min(1, len(cells) - 1)]], shut


@numba.njit(cache=True, nogil=True)
def _block_near(
    points, x0, y0, cell, nx, ny, r, inflate2, blocked, tight2, tight, hit, fine_m
):  # pragma: no cover - compiled
    """`_Grid.block_points`, compiled: each point marked on the fine raster `hit`, and the cells within
    the inflation blocked (and within the tight radius on `tight`; `tight2` < 0: none). The numpy version
    (a (points × stencil) array per step) was a third of the strategy's time. The same arithmetic in the
    same order, so the same cells to the bit (tests/strategies/test_softmax_money.py checks it against the
    numpy form)."""
    for p in range(points.shape[0]):
        px = points[p, 0]
        py = points[p, 1]
        jx = math.floor((px - x0) / fine_m)
        jy = math.floor((py - y0) / fine_m)
        if 0 <= jx < hit.shape[1] and 0 <= jy < hit.shape[0]:
            hit[jy, jx] = True
        cx0 = math.floor((px - x0) / cell)
        cy0 = math.floor((py - y0) / cell)
        for dy in range(-r, r + 1):
            iy = cy0 + dy
            if iy < 0 or iy >= ny:
                continue
            cy = (iy + 0.5) * cell + y0 - py
            for dx in range(-r, r + 1):
                ix = cx0 + dx
                if ix < 0 or ix >= nx:
                    continue
                cx = (ix + 0.5) * cell + x0 - px
                d2 = cx * cx + cy * cy
                if d2 <= inflate2:
                    blocked[iy * nx + ix] = True
                if d2 <= tight2:
                    tight[iy * nx + ix] = True


@numba.njit(cache=True, nogil=True)
def _line_clear(hit, gx0, gy0, f, px, py, qx, qy, radius_m, x0, y0, x1, y1):  # pragma: no cover - compiled
    """`_Grid.line_clear` over the window [y0:y1, x0:x1] of the fine raster, compiled (in numpy it was a
    sixth of the strategy's time): `sim.geometry.point_segment_distance`'s arithmetic in its order, so the
    same answer (tests/strategies/test_softmax_money.py checks it against the numpy form)."""
    abx = qx - px
    aby = qy - py
    length2 = abx * abx + aby * aby
    for jy in range(y0, y1):
        for jx in range(x0, x1):
            if not hit[jy, jx]:
                continue
            cx = (jx + 0.5) * f + gx0
            cy = (jy + 0.5) * f + gy0
            relx = cx - px
            rely = cy - py
            t = (relx * abx + rely * aby) / length2 if length2 > 0 else 0.0
            t = min(max(t, 0.0), 1.0)
            dx = cx - (px + t * abx)
            dy = cy - (py + t * aby)
            if math.sqrt(dx * dx + dy * dy) < radius_m:
                return False
    return True


class SoftmaxMoney:
    name = "softmax-money"

    def __init__(self, params: SoftmaxMoneyParams | None = None) -> None:
        self.p = params or SoftmaxMoneyParams()

    @property
    def params(self) -> dict[str, Any]:
        return params_to_dict(self.p)

    def reset(self, *, task: TaskInfo, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self._task = task
        self._model = task.model
        self._info = information_table(task.model)
        self._candidate_model = CandidateModel(self.p.reach_m)
        self._classes = task.model.class_variable.values
        self._v_max = self.p.speed_frac * task.agent.max_speed_mps
        self._w_max = task.agent.max_turn_rate_radps
        # The clearance a straight drive to a waypoint keeps: the inflation's (body radius + 0.1 m). With
        # 2 cm, the fine raster's 3.5 cm rounding and the arc of a turn taken at speed still grazed wall
        # ends (human-study under money, 12 seeds: 272 steps in contact, against 21 with the margin).
        self._follow_m = task.agent.radius_m + 0.1
        self._angles = np.asarray(task.depth_angles_rad)
        self._depth_max = task.passive.radius_m
        self._grid: _Grid | None = None
        self._detected: dict[str, tuple[float, float]] = {}
        self.choices_made: list[tuple[int, str, int]] = []  # (step, target, k): what the fit must read back
        self._goal: tuple[str, int, int] | None = None  # (target, features to have read in total, k)
        self._dist: np.ndarray | None = None
        self._facing = 0
        self._banned: set[int] = set()  # goal cells from which the target was not in S_I
        self._planned_k = 0
        self._explore_point: np.ndarray | None = None
        self._explore_tight = False  # the explore point was chosen on the tight grid (out of a pocket)
        self._spin_left_rad = 0.0
        self._escape_point: np.ndarray | None = None  # straight out of a wall's inflation, onto the way
        self._aside: set[str] = set()  # targets with no way known (or none found) since the last explore leg
        self._ban_rounds = 0
        self._read_at_choice = 0
        self._anchor: tuple[float, float, int] = (0.0, 0.0, 0)  # where (and when) going last moved 0.1 m

    # --- the grid ------------------------------------------------------------------------------------
    def _ensure_grid(self, obs: Observation) -> _Grid:
        if self._grid is None:
            inflate = self._task.agent.radius_m + 0.1
            tight = self._task.agent.radius_m
            if obs.obstacle_map is not None:
                boundary = np.asarray(obs.obstacle_map[-1], dtype=float)
                lo, hi = boundary.min(axis=0), boundary.max(axis=0)
                grid = _Grid(lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1], 0.2, inflate, tight)
                grid.block_polygons(obs.obstacle_map[:-1], obs.obstacle_map[-1])
            else:  # the workspace's extent is unknown: a square around the start, mapped from the depth rays
                x, y, _ = obs.pose
                grid = _Grid(x - 25.0, y - 25.0, 50.0, 50.0, 0.2, inflate, tight)
            self._grid = grid
        return self._grid

    def _sense(self, obs: Observation) -> None:
        x, y, th = obs.pose
        if obs.k >= 1:  # step 0's observation is not logged (see the module docstring)
            for v in obs.visible:
                if v.id not in self._detected:
                    a = th + v.bearing_rad
                    self._detected[v.id] = (x + v.range_m * math.cos(a), y + v.range_m * math.sin(a))
        self._aside -= {v.id for v in obs.visible}  # seen again: worth another try
        if obs.obstacle_map is None and len(obs.depth_m):
            hit = obs.depth_m < self._depth_max - 1e-6
            if hit.any():
                a = th + self._angles[hit]
                r = obs.depth_m[hit]
                pts = np.column_stack([x + r * np.cos(a), y + r * np.sin(a)])
                self._ensure_grid(obs).block_points(pts)
        if obs.obstacle_map is None and obs.contact:  # touching something the rays missed: block ahead
            ahead = self._task.agent.radius_m + 0.05
            point = np.array([[x + ahead * math.cos(th), y + ahead * math.sin(th)]])
            self._ensure_grid(obs).block_points(point)

    # --- acting --------------------------------------------------------------------------------------
    def act(self, obs: Observation) -> Action:
        self._ensure_grid(obs)
        self._sense(obs)
        if obs.k == 0:
            return Action(0.0, 0.0, mode="start")
        if self._goal is not None and self._goal[0] in obs.classified:
            self._goal = None
        if self._goal is None:
            self._decide(obs)
        if self._goal is None:
            return self._explore(obs)
        tid, total, _ = self._goal
        revealed = obs.revealed.get(tid, ())
        if len(revealed) >= total:
            self._goal = None
            return Action(0.0, 0.0, Classify(tid, self._label(revealed)), mode="classify")
        seen = next((v for v in obs.visible if v.id == tid), None)
        if seen is not None and seen.in_active and seen.range_m <= self.p.reach_m + 0.4:
            return Action(0.0, 0.0, Observe(tid), mode="read")
        return self._go_to(obs, tid)

    def _decide(self, obs: Observation) -> None:
        todo = [
            (tid, x, y, len(obs.revealed.get(tid, ())))
            for tid, (x, y) in sorted(self._detected.items())
            if tid not in obs.classified and tid not in self._aside
        ]
        if not todo:
            return
        choices, feats = candidates(obs.pose[:2], todo, obs.budget_left, self._info, self._candidate_model)
        p = choice_probabilities(feats, self.p.beta)
        tid, k = choices[int(self.rng.choice(len(choices), p=p))]
        read = len(obs.revealed.get(tid, ()))
        self._goal = (tid, read + k, k)
        self.choices_made.append((obs.k, tid, k))
        self._dist, self._facing, self._banned, self._ban_rounds = None, 0, set(), 0
        self._explore_point = self._escape_point = None
        self._read_at_choice = read
        self._anchor = (*obs.pose[:2], obs.k)

    def _label(self, revealed: tuple[str, ...]) -> str:
        compiled = self._model.compiled
        indices = [self._model.features[j].index(value) for j, value in enumerate(revealed)]
        p = compiled.posterior_table[compiled.codes(indices)]
        p = compiled.prior if math.isnan(p[0]) else p
        return self._classes[int(np.argmax(p))]

    def _steer_to(self, obs: Observation, point: np.ndarray, mode: str) -> Action:
        x, y, th = obs.pose
        error = wrap_angle(math.atan2(point[1] - y, point[0] - x) - th)
        w = max(-self._w_max, min(self._w_max, 2.5 * error))
        v = self._v_max * max(0.0, math.cos(error)) ** 4 if abs(error) < math.pi / 2 else 0.0
        return Action(v, w, mode=mode)

    def _face(self, obs: Observation, tx: float, ty: float) -> Action:
        """Turn on the spot toward the target. (Steering at it, as going does, crept forward and off the
        goal cell, then back on: a dither on one spot, see `_go_to`.)"""
        x, y, th = obs.pose
        error = wrap_angle(math.atan2(ty - y, tx - x) - th)
        return Action(0.0, max(-self._w_max, min(self._w_max, 2.5 * error)), mode="face")

    def _go_to(self, obs: Observation, tid: str) -> Action:
        grid = self._ensure_grid(obs)
        tx, ty = self._detected[tid]
        x, y, _ = obs.pose
        pos = np.array([x, y])
        here = grid.cell_of(x, y)
        if math.hypot(x - self._anchor[0], y - self._anchor[1]) > 0.1:
            self._anchor = (x, y, obs.k)
        elif obs.k - self._anchor[2] > STALL_STEPS:  # driving and not moving: pressed against something
            return self._set_aside(obs, tid)
        if self._escape_point is not None:
            if grid.blocked[here] and math.dist(self._escape_point, pos) > 0.1:
                return self._steer_to(obs, self._escape_point, "go")
            self._escape_point = None
        replan = self._dist is None or not math.isfinite(self._dist[here])
        if not replan and self._dist[here] == 0.0:
            self._facing += 1
            self._anchor = (x, y, obs.k)  # standing here is the plan
            if self._facing > 30:  # 3 s here and still not in S_I (unseen wall between): try other cells
                self._ban_rounds += 1
                if self._ban_rounds > BAN_ROUNDS:  # nowhere it is seen from (a false alarm, or walled off)
                    return self._set_aside(obs, tid)
                self._banned |= set(np.flatnonzero(np.hypot(*(grid.centres - (x, y)).T) <= 0.5).tolist())
                self._dist, self._facing = None, 0
            return self._face(obs, tx, ty)  # at the goal: turn it into S_I
        # `_facing` is not reset when the turn takes the body off the goal cell: it used to be, and facing a
        # false alarm at a cell's edge (lab-3 under time, seed 12) went face, off, back, face for 144 s, the
        # 3 s never reached, spinning 34 full turns on one spot (testkit/stuck.py's spinning check).
        if not replan:
            point, blocked = grid.waypoint(here, self._dist, pos, self._follow_m)
            replan = blocked and obs.k - self._planned_k >= 3  # a wall seen since (at most every 0.3 s)
        if replan:
            self._plan_to_target(grid, tx, ty, here, pos, obs)
            assert self._dist is not None
            if not math.isfinite(self._dist[here]):
                self._escape_point = self._escape(grid, pos, self._dist)
                if self._escape_point is None:  # no known way there from anywhere it can drive to
                    return self._set_aside(obs, tid)
                return self._steer_to(obs, self._escape_point, "go")
            if self._dist[here] == 0.0:
                return self._face(obs, tx, ty)
            point, _ = grid.waypoint(here, self._dist, pos, self._follow_m)
        assert point is not None
        return self._steer_to(obs, point, "go")

    def _plan_to_target(
        self, grid: _Grid, tx: float, ty: float, here: int, pos: np.ndarray, obs: Observation
    ) -> None:
        """Distances to the cells within `reach_m` of the target with line of sight, searched near first
        and over the whole grid if nothing near the agent reaches them (a way round a long wall)."""
        r = math.ceil(self.p.reach_m / grid.cell) + 1
        ix, iy = int((tx - grid.x0) / grid.cell), int((ty - grid.y0) / grid.cell)
        box = grid._flat[max(0, iy - r) : iy + r + 1, max(0, ix - r) : ix + r + 1].ravel()
        near = box[np.hypot(grid.centres[box, 0] - tx, grid.centres[box, 1] - ty) <= self.p.reach_m]
        near = near[~grid.blocked[near] & ~np.isin(near, list(self._banned))]
        if obs.obstacle_map is not None and len(near):
            sight = ~segments_blocked(
                grid.centres[near], np.tile([tx, ty], (len(near), 1)), obs.obstacle_map[:-1]
            )
            near = near[sight]
        self._dist, self._planned_k = grid.distances(near, here), obs.k
        around = np.hypot(*(grid.centres - pos).T) <= ESCAPE_M
        if not np.isfinite(self._dist[around]).any():
            self._dist = grid.distances(near, here, margin_m=math.inf)

    def _escape(self, grid: _Grid, pos: np.ndarray, cost: np.ndarray | None) -> np.ndarray | None:
        """Where to leave a wall's inflation for (its centre is nearer a wall than the grid's margin, so
        its own cell connects to nothing): the cell clear of the inflation, within `ESCAPE_M`, that
        minimises the straight drive there plus `cost` from there (the way on; None: any), among those
        the body itself reaches in a straight line without touching anything hit (`_Grid.line_clear`,
        at the body's radius less 5 cm: it is touching the wall it leaves). None if there is none.

        Why a straight escape checked against what was hit, not the nearest reachable cell: the
        nearest cell from which a way is known can lie across the wall; the agent used to head for it,
        or straight for the target when none was near, and stayed pressed there (79-97 % of 200 s in
        contact on webots-b and lab-3). The grid cannot say which cells the body reaches from
        inside its inflation; the raster of hit points can."""
        gap = np.hypot(*(grid.centres - pos).T)
        ok = (gap <= ESCAPE_M) & ~grid.blocked
        if cost is not None:
            ok &= np.isfinite(cost)
        cells = np.flatnonzero(ok)
        if len(cells) == 0:
            return None
        score = gap[cells] + (0.0 if cost is None else cost[cells])
        clearance = self._task.agent.radius_m - 0.05
        for cell in cells[np.argsort(score, kind="stable")][:ESCAPE_TRIES]:
            if grid.line_clear(pos, grid.centres[cell], clearance):
                return grid.centres[cell]
        return None

    def _set_aside(self, obs: Observation, tid: str) -> Action:
        """Give up the current target for now: it is not chosen again before the next explore leg ends
        or it is in view again. A choice given up before any feature was read left no trace in the log,
        so it leaves `choices_made` too; the fit (`decisions_from_log`) then dates the next choice to the
        decision point of the one given up, the only approximation a give-up brings into it (none happens
        on human-study: tests/strategies/fit/test_money.py reads every choice back exactly).
        Why give up rather than insist: a false alarm (lab-3's, drawn short of a wall) is never seen
        again, and a target with no known way is reached, if at all, by exploring first."""
        self._aside.add(tid)
        if (
            self.choices_made
            and self.choices_made[-1][1] == tid
            and len(obs.revealed.get(tid, ())) == self._read_at_choice
        ):
            self.choices_made.pop()
        self._goal, self._dist, self._escape_point = None, None, None
        return Action(0.0, 0.0, mode="give-up")

    def _explore(self, obs: Observation) -> Action:
        grid = self._ensure_grid(obs)
        x, y, _ = obs.pose
        pos = np.array([x, y])
        here = grid.cell_of(x, y)
        if self._spin_left_rad > 0:
            self._spin_left_rad -= self._w_max * self._task.dt_s
            return Action(0.0, self._w_max, mode="explore")
        if self._explore_point is None or math.hypot(*(self._explore_point - (x, y))) < 0.3:
            if self._explore_point is not None:
                self._spin_left_rad = 2 * math.pi
                self._aside.clear()  # new ground seen: try again what had no way
            # A random reachable cell within 6 m: far enough to see new ground, near enough to plan cheaply.
            field = grid.distances(np.array([here]), here, margin_m=6.0)
            reachable = np.flatnonzero((field <= 6.0) & (field > 1.0) & ~grid.blocked)
            self._explore_tight = False
            if len(reachable) == 0 and not grid.blocked[here] and grid.tight is not None:
                # A pocket: the margin closes every way out of here that the body fits through (a box
                # 0.6 m from a wall, the 0.4 m robot between). It turned there for 580 s; now it leaves
                # on the grid without the margin, and is back on the inflated one at the next point.
                field = grid.distances(np.array([here]), here, margin_m=6.0, blocked=grid.tight)
                reachable = np.flatnonzero((field <= 6.0) & (field > 1.0) & ~grid.tight)
                self._explore_tight = len(reachable) > 0
            if len(reachable) == 0:  # inside the inflation of a wall (pressed against it): get out first
                return self._leave_wall(obs, grid)
            self._explore_point = grid.centres[int(self.rng.choice(reachable))]
            self._dist = None
        goal = np.array([grid.cell_of(*self._explore_point)])
        on = grid.tight if self._explore_tight else None
        if self._dist is None or not math.isfinite(self._dist[here]):
            self._dist, self._planned_k = grid.distances(goal, here, blocked=on), obs.k
        point, blocked = grid.waypoint(here, self._dist, pos, self._follow_m, blocked=on)
        if blocked and obs.k - self._planned_k >= 3:
            self._dist, self._planned_k = grid.distances(goal, here, blocked=on), obs.k
            point, _ = grid.waypoint(here, self._dist, pos, self._follow_m, blocked=on)
        if point is None or not math.isfinite(self._dist[here]):
            self._explore_point = None
            return Action(0.0, self._w_max, mode="explore")
        return self._steer_to(obs, point, "explore")

    def _leave_wall(self, obs: Observation, grid: _Grid) -> Action:
        """Head for the nearest cell clear of every wall's inflation that the body reaches straight
        (`_escape`), else for the nearest clear cell. The body itself is in free space, only its centre
        is nearer a wall than the inflation, so moving away from that wall is always possible. (It used
        to leave along the longest depth ray, which runs along the wall it touches, or into the corner
        it is in: pinned there for 577 of 600 s.)"""
        x, y, _ = obs.pose
        point = self._escape(grid, np.array([x, y]), None)
        if point is None:
            clear = np.flatnonzero(~grid.blocked)
            if len(clear) == 0:
                return Action(0.0, self._w_max, mode="explore")
            gap = np.hypot(*(grid.centres[clear] - (x, y)).T)
            point = grid.centres[clear[int(np.argmin(gap))]]
        return self._steer_to(obs, point, "explore")
