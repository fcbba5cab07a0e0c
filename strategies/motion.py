"""Driving a body along waypoints with its depth rays: the motion frontier exploration
(`strategies.frontier`) and the §Money planners (`strategies.planning.planner`) share.

| piece | does |
|---|---|
| `Corridor` | the free distance straight ahead: how far the body drives before it touches what a ray hit |
| `Drive` | turn-then-go toward a heading error: turn in place beyond `turn_in_place_rad`, else drive |
|         | at speed × cos²(error), slowing from `slow_gap_m` to a stop at `stop_gap_m` of free corridor |
| `next_waypoint` | pure pursuit on a waypoint path: the first waypoint at least `lookahead_m` away |
| `Backoff` | reverse a few steps when the way ahead is shut (the way the body came is free) |
| `Progress` | no progress: moved less than `stuck_m` over the last `stuck_steps` steps |
| `Wander` | random headings drawn from the seed, a new one when blocked ahead or touching something |

The deciding (when to plan, what a stall means, which mode a step shows) stays with each strategy; these
pieces hold the numbers, so that the two agents drive alike.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numba
import numpy as np

from sim.geometry import wrap_angle
from sim.interface import TaskInfo

SKIN_M = 0.02  # the corridor is the body's width plus this on each side


@numba.njit(cache=True, nogil=True)
def front_gap(depth, cos_a, sin_a, max_range, reach):  # pragma: no cover - compiled
    """How far a disc of radius `reach` can drive straight ahead before touching a ray's hit point.

    Compiled: it runs every step, and numpy's version of the same numbers costs ~30 times as much."""
    best = math.inf
    for r in range(depth.shape[0]):
        d = depth[r]
        if d >= max_range - 1e-6:
            continue
        lateral = d * sin_a[r]
        ahead = d * cos_a[r]
        if ahead > 0.0 and abs(lateral) < reach:
            best = min(best, ahead - math.sqrt(reach * reach - lateral * lateral))
    return best


class Corridor:
    """The free distance ahead of the body, read from one step's depth rays (`free_m`)."""

    def __init__(self, task: TaskInfo) -> None:
        angles = np.asarray(task.depth_angles_rad, dtype=float)
        self._cos = np.cos(angles)
        self._sin = np.sin(angles)
        self._range_m = task.passive.radius_m  # a reading at S_P's radius is no hit
        self._reach_m = task.agent.radius_m + SKIN_M

    def free_m(self, depth_m: np.ndarray) -> float:
        return front_gap(depth_m, self._cos, self._sin, self._range_m, self._reach_m)


class DriveParams(Protocol):
    """The fields of an agent's parameters that set its `Drive` (frontier's and the planners' have them)."""

    turn_gain: float
    turn_in_place_rad: float
    stop_gap_m: float
    slow_gap_m: float


def check_stop_gaps(owner: str, params: DriveParams) -> None:
    """For a parameter class's `__post_init__`: the corridor must slow the body before it stops it."""
    if not params.slow_gap_m > params.stop_gap_m:
        raise ValueError(
            f"{owner}.slow_gap_m ({params.slow_gap_m!r}) must be > stop_gap_m ({params.stop_gap_m!r})"
        )


@dataclass(frozen=True)
class Drive:
    """The steering law: a heading error and the free corridor ahead in, (v, ω) out."""

    speed_mps: float  # forward speed when clear
    turn_rate_radps: float  # |ω| at most
    turn_gain: float  # ω = gain · heading error, clipped
    turn_in_place_rad: float  # beyond this heading error: turn without driving
    stop_gap_m: float  # no forward motion with this much free corridor (see `shut`)
    slow_gap_m: float  # full speed only beyond this
    # `shut` at exactly `stop_gap_m`. Right: the parameters of both agents say "this clear or less", and
    # at that gap the speed below is already 0 (so a shut way that is not "shut" stands the body still
    # instead of backing it off). Frontier exploration was written with `<` and keeps it (False) so that
    # its runs repeat bit for bit; the two differ only when the corridor is exactly `stop_gap_m`.
    shut_at_stop_gap: bool = True

    @classmethod
    def of(
        cls, params: DriveParams, speed_mps: float, turn_rate_radps: float, *, shut_at_stop_gap: bool = True
    ) -> Drive:
        """The drive an agent's parameters set, at its top speed and turn rate."""
        return cls(
            speed_mps=speed_mps,
            turn_rate_radps=turn_rate_radps,
            turn_gain=params.turn_gain,
            turn_in_place_rad=params.turn_in_place_rad,
            stop_gap_m=params.stop_gap_m,
            slow_gap_m=params.slow_gap_m,
            shut_at_stop_gap=shut_at_stop_gap,
        )

    def shut(self, free_m: float) -> bool:
        """The corridor ahead is too short to drive into."""
        return free_m <= self.stop_gap_m if self.shut_at_stop_gap else free_m < self.stop_gap_m

    def blocked(self, error_rad: float, free_m: float) -> bool:
        """The way toward a heading error is shut: the body faces it (it would drive, not turn) and the
        corridor ahead is too short. The caller backs off (`Backoff`) and plans again."""
        return self.shut(free_m) and abs(error_rad) <= self.turn_in_place_rad

    def turn(self, error_rad: float) -> float:
        """ω toward a heading error."""
        return max(-self.turn_rate_radps, min(self.turn_rate_radps, self.turn_gain * error_rad))

    def steer(self, error_rad: float, free_m: float) -> tuple[float, float]:
        """(v, ω): turn in place beyond `turn_in_place_rad` or when the way is shut; else drive, slower
        as the heading error grows and as the corridor ahead closes."""
        w = self.turn(error_rad)
        if abs(error_rad) > self.turn_in_place_rad or self.shut(free_m):
            return 0.0, w
        slow = min(1.0, (free_m - self.stop_gap_m) / (self.slow_gap_m - self.stop_gap_m))
        return self.speed_mps * math.cos(error_rad) ** 2 * slow, w


def heading_error(pose: tuple[float, float, float], x_m: float, y_m: float) -> float:
    """The turn from the pose's heading to the bearing of (x, y), wrapped to [-π, π)."""
    return wrap_angle(math.atan2(y_m - pose[1], x_m - pose[0]) - pose[2])


def next_waypoint(path: Sequence[Sequence[float]], i: int, x_m: float, y_m: float, lookahead_m: float) -> int:
    """Pure pursuit: from waypoint `i` on, the first one at least `lookahead_m` from (x, y), else the last."""
    last = len(path) - 1
    while i < last and math.hypot(path[i][0] - x_m, path[i][1] - y_m) < lookahead_m:
        i += 1
    return i


class Backoff:
    """Reversing `steps` steps in a straight line: the way the body came is free."""

    def __init__(self, steps: int, speed_mps: float) -> None:
        self.steps = steps
        self.velocity_mps = -speed_mps
        self._left = 0

    def start(self) -> float:
        """Begin backing off; returns this step's (reverse) velocity."""
        self._left = self.steps - 1
        return self.velocity_mps

    def step(self) -> bool:
        """Whether this step still backs off (then at `velocity_mps`)."""
        if self._left > 0:
            self._left -= 1
            return True
        return False

    def cancel(self) -> None:
        self._left = 0


class Progress:
    """No progress: moved less than `stuck_m` over the last `stuck_steps` steps, checked once every
    `stuck_steps` (a stall is reported once, and the watch starts again from there)."""

    def __init__(self, stuck_steps: int, stuck_m: float, *, k: int = 0) -> None:
        self.stuck_steps = stuck_steps
        self.stuck_m = stuck_m
        self._ref = (0.0, 0.0, k)

    def restart(self, x_m: float, y_m: float, k: int) -> None:
        """Measure progress from here and now."""
        self._ref = (x_m, y_m, k)

    def stalled(self, x_m: float, y_m: float, k: int) -> bool:
        rx, ry, rk = self._ref
        if k - rk < self.stuck_steps:
            return False
        self._ref = (x_m, y_m, k)
        return math.hypot(x_m - rx, y_m - ry) < self.stuck_m


class Wander:
    """Wandering: a random heading drawn from the seed, a new one once the body faces it (within 0.1 rad)
    and the corridor ahead is under `turn_away_gap_m` or it touches something. Given the depth rays, the
    new heading is drawn among the rays along which the body fits for `OPEN_M` (uniformly over all
    headings if there is none): drawn blind, in a doorway nearly every heading is blocked, and the robot
    turned from one to the next on the spot (cells-explore in a corridor world's door: 3.4 turns in 20 s)."""

    OPEN_M = 1.0

    def __init__(self, rng: np.random.Generator, turn_away_gap_m: float, body_radius_m: float = 0.0) -> None:
        self._rng = rng
        self.turn_away_gap_m = turn_away_gap_m
        self.body_radius_m = body_radius_m
        self.heading_rad: float | None = None  # drawn at the first step of a wander

    def restart(self) -> None:
        """The next wander starts on a new heading."""
        self.heading_rad = None

    def error(
        self,
        theta_rad: float,
        free_m: float,
        contact: bool,
        depth_m: np.ndarray | None = None,
        angles_rad: np.ndarray | None = None,
    ) -> float:
        """This step's heading error (a new heading, if drawn, is steered for from the next step);
        `depth_m` at `angles_rad` (body frame) are this step's depth rays."""
        if self.heading_rad is None:
            self.heading_rad = self._draw()
        error = wrap_angle(self.heading_rad - theta_rad)
        if abs(error) < 0.1 and (free_m < self.turn_away_gap_m or contact):
            open_rays = self._open_rays(depth_m, angles_rad)
            if len(open_rays):
                assert angles_rad is not None
                ray = int(open_rays[self._rng.integers(len(open_rays))])
                self.heading_rad = wrap_angle(theta_rad + float(angles_rad[ray]))
            else:
                self.heading_rad = self._draw()
        return error

    def _open_rays(self, depth_m: np.ndarray | None, angles_rad: np.ndarray | None) -> np.ndarray:
        """The rays along which the body fits for `OPEN_M`: no ray's end point lies in the body-wide
        corridor `OPEN_M` long along it (a ray through a slit, or past a corner beside it, is no way out)."""
        if depth_m is None or angles_rad is None or len(depth_m) == 0:
            return np.zeros(0, dtype=int)
        delta = angles_rad[None, :] - angles_rad[:, None]  # ray j as seen from heading i
        ahead = depth_m[None, :] * np.cos(delta)
        aside = depth_m[None, :] * np.abs(np.sin(delta))
        in_corridor = (ahead > 0) & (ahead < self.OPEN_M - 1e-6) & (aside < self.body_radius_m)
        return np.flatnonzero(~in_corridor.any(axis=1))

    def _draw(self) -> float:
        return float(self._rng.uniform(-math.pi, math.pi))
