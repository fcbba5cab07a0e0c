"""Frontier exploration (Yamauchi 1997): drive to the nearest frontier of an occupancy grid built from depth.

Not in the paper: the baseline a roboticist would try first. It reads only the `Observation` and the
`TaskInfo`.

Each step (`FrontierExplore.act`):

| priority | when | does | `mode` |
|---|---|---|---|
| 1 | π_I has a candidate (an unclassified target in S_I) | stand still, observe / classify it | `interact` |
| 2 | an unclassified target is visible | π_P: steer toward the nearest | `pursue` |
| 3 | a frontier is reachable | follow the planned path to the nearest frontier | `frontier` |
| 4 | no frontier is reachable | turn in place once (a full turn) and look again | `frontier-spin` |
| 5 | still none after the turn | wander: random heading, a new one at an obstacle | `frontier-wander` |

Before deciding, the grid is updated from the depth rays once the pose has moved `rescan_m` or turned
`rescan_rad` since the last update; the free distance ahead is read from the rays every step.

The map, its inflation, what a frontier goal is and how the nearest is found are the grid's
(`strategies.occupancy`: a `grid_side_m` square of `cell_m` cells centred on the first pose, `clearance_m`
of margin, `margin_cost` and `lethal_cost` in the search). What is chosen here, where Yamauchi leaves
things open (or where this setting differs):

- **Goals.** "Nearest" is by path cost; with `turn_weight` > 0 (off by default) the turn to face a goal
  is priced as the distance the body drives in that time. Goals nearer than `min_goal_m` are taken only
  when no farther one exists: the unknown ring behind a forward-looking 90° sensor would otherwise be
  the goal at every step. `min_goal_m` is capped at S_P's radius in effect: farther goals lie behind or
  beside the known swath and the agent turns back and forth between them (webots-a-7 under fog, 600 s,
  share of the reachable area passed within 1 m, measured before the cap: 0.8 m → 47 %, 1.0 m → 66 %,
  1.5 m → 4 %).
- **Following.** Pure pursuit on the cell path (`lookahead_m`), turning in place when the heading error
  exceeds `turn_in_place_rad`. Speed drops with the free distance ahead in the body's swept corridor
  (from the depth rays, every step); below `stop_gap_m` forward motion stops, and when the path leads
  that way the agent backs off `backoff_steps` (the way it came is free) and plans again
  (`strategies.motion`, shared with the planners).
- **Replanning.** On reaching the goal (a goal reached that is still a frontier is banned: what lies
  beyond stays out of sight from there); when the goal is no longer a goal (seen, or now too near a
  wall), once `min_replan_steps` have passed; on a new contact; when blocked ahead; after pursuing or
  interacting; and every `replan_every_steps`. A goal not reached in time (twice the path's length at
  full speed, plus half a turn, plus `goal_slack_s`) or with no progress (`stuck_m` in `stuck_steps`) is
  banned within `ban_radius_m` — Yamauchi marks such frontiers inaccessible.
- **No frontier left.** Yamauchi stops. Here time may remain and targets may be unclassified, so the
  agent turns in place once (the sensor covers 90°; what is behind is unknown), then wanders on random
  headings drawn from the seed (a new one when blocked ahead), looking for a frontier again every
  `wander_replan_steps`. Yamauchi's 360° sweep at each reached frontier is not done: the forward sensor
  sees new ground while driving.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.geometry import wrap_angle
from sim.interface import Action, Observation, TaskInfo
from strategies.motion import (
    Backoff,
    Corridor,
    Drive,
    Progress,
    Wander,
    check_stop_gaps,
    heading_error,
    next_waypoint,
)
from strategies.occupancy import OccupancyGrid
from strategies.params import check_fields, params_to_dict
from strategies.targets import TargetPolicyFields


@dataclass(frozen=True)
class FrontierParams(TargetPolicyFields):  # plus π_I's and π_P's fields
    # map
    cell_m: float = 0.1
    grid_side_m: float = 50.0  # a 20 m world from any start, plus the sensor's reach
    rescan_m: float = 0.05  # mark the depth rays again once moved this far …
    rescan_rad: float = 0.05  # … or turned this much since the last marking
    clearance_m: float = 0.1  # wanted gap between the body and a wall (the margin band)
    margin_cost: float = 8.0  # cost factor of a cell in the margin band
    lethal_cost: float = 500.0  # cost factor of a cell the body cannot occupy without touching a wall
    # goals and replanning
    turn_weight: float = 0.0  # goal cost += this · (v_max / ω_max) · |turn to face the goal|; 0: Yamauchi
    min_goal_m: float = 1.0  # capped at the S_P radius in effect (see the docstring)
    goal_reached_m: float = 0.3
    replan_every_steps: int = 40
    min_replan_steps: int = 10
    goal_slack_s: float = 5.0
    stuck_steps: int = 40
    stuck_m: float = 0.1
    ban_radius_m: float = 0.5
    # motion
    speed_frac: float = 1.0  # of the body's maximum speed
    turn_gain: float = 2.5  # ω = gain · heading error (clipped)
    lookahead_m: float = 0.3
    turn_in_place_rad: float = 1.0
    stop_gap_m: float = 0.05  # stop forward motion when the corridor ahead is this clear or less
    slow_gap_m: float = 0.5  # full speed only beyond this free distance ahead
    backoff_steps: int = 5  # reverse this many steps when the path runs into what the rays see
    backoff_speed_frac: float = 0.3
    wander_replan_steps: int = 100

    def __post_init__(self) -> None:
        check_fields(
            self,
            "FrontierParams",
            ("cell_m", "grid_side_m", "lookahead_m", "goal_reached_m"),
            lambda v: v > 0,
            "> 0",
        )
        check_fields(
            self,
            "FrontierParams",
            ("replan_every_steps", "min_replan_steps", "stuck_steps", "wander_replan_steps", "backoff_steps"),
            lambda v: v >= 1,
            ">= 1",
        )
        check_stop_gaps("FrontierParams", self)
        if self.grid_side_m / self.cell_m > 4000:
            raise ValueError(
                f"FrontierParams: grid_side_m / cell_m = {self.grid_side_m / self.cell_m:g} cells a side "
                "is too many (at most 4000); use larger cells or a smaller grid"
            )


class FrontierExplore:
    """Nearest-frontier exploration with π_I / π_P for targets (see the module docstring)."""

    name = "frontier"

    def __init__(self, params: FrontierParams | None = None) -> None:
        self._p = params or FrontierParams()

    @property
    def params(self) -> dict[str, Any]:
        return params_to_dict(self._p)

    def reset(self, *, task: TaskInfo, seed: int) -> None:
        p = self._p
        self._task = task
        self._targets = p.greedy_targets(task)
        self._angles = np.asarray(task.depth_angles_rad, dtype=float)
        self._range_m = task.passive.radius_m
        self._v_max = p.speed_frac * task.agent.max_speed_mps
        self._w_max = task.agent.max_turn_rate_radps
        self._radius_m = task.agent.radius_m
        self._min_goal_m = min(p.min_goal_m, self._range_m)
        self._corridor = Corridor(task)
        # `<` at the stop gap, as this agent was written (`Drive` says why `<=` is right).
        self._drive = Drive.of(p, self._v_max, self._w_max, shut_at_stop_gap=False)
        self._backoff = Backoff(p.backoff_steps, p.backoff_speed_frac * self._v_max)
        self._progress = Progress(p.stuck_steps, p.stuck_m)
        self._wander = Wander(np.random.default_rng(seed), p.stop_gap_m + 0.1, task.agent.radius_m)
        self.grid_: OccupancyGrid | None = None  # learned: made at the first observation, centred on its pose
        self._scanned_pose: tuple[float, float, float] | None = None
        self._front_gap_m = math.inf
        self._path: list[list[float]] | None = None  # cell centres [x, y], start first
        self._goal_xy: tuple[float, float] | None = None
        self._path_i = 0
        self._goal_cell = -1
        self._plan_k = 0
        self._deadline_k = 0
        self._replan = True
        self._resume = True  # the next exploring step starts afresh (first step, or after a target)
        self._in_contact = False
        self._fallback = "none"  # "none", "spin" or "wander"
        self._spin_left = 0
        self._wander_k = 0

    # --------------------------------------------------------------------------------------------
    def act(self, obs: Observation) -> Action:
        pose = obs.pose
        if self.grid_ is None:
            p = self._p
            self.grid_ = OccupancyGrid(
                cell_m=p.cell_m,
                side_m=p.grid_side_m,
                body_radius_m=self._radius_m,
                clearance_m=p.clearance_m,
                origin_m=(pose[0], pose[1]),
            )
        if pose != self._scanned_pose:
            self._front_gap_m = self._corridor.free_m(obs.depth_m)
            last = self._scanned_pose
            # The map is updated once the view has changed enough to matter (every step while turning,
            # about every other step at full speed); standing still sees nothing new.
            if (
                last is None
                or abs(wrap_angle(pose[2] - last[2])) >= self._p.rescan_rad
                or math.hypot(pose[0] - last[0], pose[1] - last[1]) >= self._p.rescan_m
            ):
                self.grid_.scan(pose, self._angles, obs.depth_m, self._range_m)
                self._scanned_pose = pose

        greedy = self._targets.action(obs)
        if greedy is not None:
            self._resume = True
            return greedy
        return self._explore(obs)

    # --------------------------------------------------------------------------------------------
    def _explore(self, obs: Observation) -> Action:
        p = self._p
        x, y, theta = obs.pose
        k = obs.k
        contact_onset = obs.contact and not self._in_contact
        self._in_contact = obs.contact
        if self._resume:
            self._resume = False
            self._replan = True
            self._backoff.cancel()
            self._progress.restart(x, y, k)
            self._wander_k = k - p.wander_replan_steps  # in the wander fallback: look for a frontier now
        if self._backoff.step():
            return Action(self._backoff.velocity_mps, 0.0, mode="frontier")
        if self._fallback != "none":
            return self._fallback_action(obs)

        if self._path is not None and (self._progress.stalled(x, y, k) or k >= self._deadline_k):
            self._ban_goal()
            self._replan = True
        since = k - self._plan_k
        replan = self._replan or contact_onset or self._path is None or since >= p.replan_every_steps
        if not replan:
            gx, gy = self._goal_xy
            if math.hypot(gx - x, gy - y) <= p.goal_reached_m:
                if self.grid_.is_goal(self._goal_cell):  # reached, yet what lies beyond stayed unseen
                    self._ban_goal()
                replan = True
            elif since >= p.min_replan_steps and not self.grid_.is_goal(self._goal_cell):
                replan = True
        if replan and not self._plan(x, y, theta, k):
            self._fallback = "spin"
            self._spin_left = math.ceil(2.0 * math.pi / (self._w_max * self._task.dt_s))
            return self._fallback_action(obs)
        return self._follow(obs.pose)

    def _ban_goal(self) -> None:
        gx, gy = self._goal_xy
        self.grid_.ban(gx, gy, self._p.ban_radius_m)
        self._deadline_k = -1  # the next goal gets a fresh deadline

    def _plan(self, x: float, y: float, theta: float, k: int) -> bool:
        p = self._p
        found = self.grid_.nearest_frontier(
            x,
            y,
            min_goal_m=self._min_goal_m,
            margin_cost=p.margin_cost,
            lethal_cost=p.lethal_cost,
            heading_rad=theta,
            turn_cost_m_per_rad=p.turn_weight * self._v_max / self._w_max,
        )
        self._replan = False
        self._plan_k = k
        if found is None:
            self._path = None
            return False
        self._goal_cell, path, length_m = found
        old = self._goal_xy
        self._path = path.tolist()  # lists index faster than arrays in the per-step loop
        self._path_i = 0
        self._goal_xy = (self._path[-1][0], self._path[-1][1])
        # The deadline is per goal: a replan toward (nearly) the same goal keeps it.
        if self._deadline_k < 0 or old is None or math.dist(old, self._goal_xy) > p.ban_radius_m:
            allowed_s = 2.0 * length_m / self._v_max + math.pi / self._w_max + p.goal_slack_s
            self._deadline_k = k + math.ceil(allowed_s / self._task.dt_s)
        return True

    def _follow(self, pose: tuple[float, float, float]) -> Action:
        path = self._path
        i = self._path_i = next_waypoint(path, self._path_i, pose[0], pose[1], self._p.lookahead_m)
        gx, gy = path[i]
        dx, dy = gx - pose[0], gy - pose[1]
        if dx * dx + dy * dy < 1e-12:  # a one-cell path: the agent is on its goal
            return Action(0.0, 0.0, mode="frontier")
        error = heading_error(pose, gx, gy)
        if self._drive.blocked(error, self._front_gap_m):
            # Blocked where the path leads: back off (the way it came is free), then plan again.
            self._replan = True
            return Action(self._backoff.start(), 0.0, mode="frontier")
        return Action(*self._steer(error), mode="frontier")

    def _steer(self, error_rad: float) -> tuple[float, float]:
        # Wrapped once more, as this agent always did: it changes only an error of exactly +π (to -π,
        # the side it turns to), and keeps its runs the same to the bit.
        return self._drive.steer(wrap_angle(error_rad), self._front_gap_m)

    # --------------------------------------------------------------------------------------------
    def _fallback_action(self, obs: Observation) -> Action:
        """No frontier: one full turn in place, then wander, looking for a frontier now and then."""
        p = self._p
        x, y, theta = obs.pose
        k = obs.k
        if self._fallback == "spin":
            if self._spin_left > 0:
                self._spin_left -= 1
                return Action(0.0, self._w_max, mode="frontier-spin")
            if self._plan(x, y, theta, k):
                self._fallback = "none"
                return self._follow(obs.pose)
            self._fallback = "wander"
            self._wander_k = k
            self._wander.restart()
        elif k - self._wander_k >= p.wander_replan_steps:
            self._wander_k = k
            if self._plan(x, y, theta, k):
                self._fallback = "none"
                self._progress.restart(x, y, k)
                return self._follow(obs.pose)
        error = self._wander.error(theta, self._front_gap_m, obs.contact, obs.depth_m, self._angles)
        return Action(*self._steer(error), mode="frontier-wander")
