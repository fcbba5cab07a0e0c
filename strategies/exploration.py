"""Exploration heuristics of §"Sensory Deprivation (Fog Pressure)", and strategies built on them.

Each heuristic turns an `Observation` into a motion (v, ω) from local information only — the depth rays
across S_P, contact and the agent's own (odometry) pose:

| heuristic | paper | behaviour |
|---|---|---|
| `WallFollow` | π1 | keeps a wall on one side at a set distance; arcs toward that side to find one |
| `AreaCoverage` | π2 | boustrophedon sweeps: straight lanes, at an obstacle a U-turn one lane over |
| `RandomWalk` | π3 | turn to a random heading, drive straight for a random time or until blocked |
| `ForwardMotion` | ForwardExplore | mostly forward; a turn with low probability or when blocked |

The sensors reach only across S_P (90° ahead, 1 m under fog), so "a wall on the right" is what the rays
between −45° and −20° see, and its distance is range · |sin(angle)|.

`Greedy(explorer)` is the standalone strategy the paper compares: the greedy target policies first
(π_I on a target in S_I, π_P toward a visible one), the heuristic otherwise. AdaptiveSwitch lives in
`strategies.adaptive`.

Likelihoods (for fitting logged sessions, `strategies.fit.fog`). A heuristic's
`action_probability(obs, observed_class)` is the probability that it, in its current state, issues a
motion of class `observed_class` (`motion_class`: still, spin left/right, forward, arc left/right, from
(v, ω) relative to the body's limits) at this observation, and advances its state as if it had. Motion is
scored by class, not by density: a person (or a slightly different body) never repeats a controller's
exact (v, ω), but does repeat "turning on the spot to the left", and the classes keep the heuristics apart.
`WallFollow` and `AreaCoverage` are deterministic given the observations: they run their own `motion` and
score 1 or 0. `RandomWalk` and `ForwardMotion` draw a turn (direction, magnitude) and, for the walk, a leg
length; their probabilities marginalise those draws analytically (`_TurnDraw`: the chance that a turn of
the drawn magnitude has ended by the heading the agent has now reached), and the heading where an observed
turn stopped is taken as its goal (within the heuristics' own 0.05 rad alignment tolerance).

One file, over 600 lines: the four heuristics are what AdaptiveSwitch switches among and what the fog fit
replays, each a short class on the shared `Depth` reading and `_TurnDraw` likelihood; side by side, the
table above is the map, and each heuristic's section is read against the others'.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from sim.geometry import wrap_angle
from sim.interface import Action, Observation, TaskInfo
from strategies.params import params_to_dict
from strategies.targets import GreedyTargets, TargetPolicyFields

ALIGNED_RAD = 0.05  # a turn toward a goal heading has ended when the heading is this close to it

# Motion classes: (v, ω) read as what an observer would call it. "In place" is |v| below a quarter of
# the top speed (the wall follower's back-off and creep count as turning on the spot); turning means |ω|
# above 5 % of the top turn rate on the spot (a heading controller near its goal, 3 · 0.05 rad, still
# counts) and above 30 % while moving (steering corrections of a straight leg do not).
MOTION_CLASSES = ("still", "spin-left", "spin-right", "forward", "arc-left", "arc-right")
STILL, SPIN_LEFT, SPIN_RIGHT, FORWARD, ARC_LEFT, ARC_RIGHT = range(len(MOTION_CLASSES))
_IN_PLACE_V_FRAC = 0.25
_SPIN_W_FRAC = 0.05
_ARC_W_FRAC = 0.3


def motion_class(v_mps: float, w_radps: float, max_speed_mps: float, max_turn_rate_radps: float) -> int:
    """The class (index into `MOTION_CLASSES`) of a motion command."""
    if abs(v_mps) < _IN_PLACE_V_FRAC * max_speed_mps:
        if abs(w_radps) <= _SPIN_W_FRAC * max_turn_rate_radps:
            return STILL
        return SPIN_LEFT if w_radps > 0 else SPIN_RIGHT
    if abs(w_radps) <= _ARC_W_FRAC * max_turn_rate_radps:
        return FORWARD
    return ARC_LEFT if w_radps > 0 else ARC_RIGHT


class _TurnDraw:
    """A turn toward a drawn goal heading, tracked from the observed headings for the likelihood.

    The goal is (start heading) + dir · M with dir = ±1 (probability ½ each) and M drawn from U(lo, hi);
    the heuristic turns toward it and stops once within `ALIGNED_RAD`. Given the angle A turned so far
    (in dir), the turn is still going at this step with probability S(A + ALIGNED_RAD) / S(A_prev +
    ALIGNED_RAD), S the survival function of M. The heading controllers do not overshoot, so A grows.
    """

    def __init__(self, lo_rad: float, hi_rad: float, theta_rad: float) -> None:
        self.lo, self.hi = lo_rad, hi_rad
        self.theta = theta_rad  # the heading of the last step seen
        self.turned = 0.0  # angle turned in `direction` since the draw
        self.direction = 0  # 0: not seen yet (first step of the turn)
        self.survived = 1.0  # S(turned_prev + ALIGNED_RAD) of the last step

    def _survival(self, m: float) -> float:
        return float(min(1.0, max(0.0, (self.hi - m) / (self.hi - self.lo))))

    def step(self, theta_rad: float) -> tuple[float, float]:
        """(P(still turning left), P(still turning right)) at this heading, before seeing the action."""
        if self.direction == 0:
            going = self._survival(ALIGNED_RAD)  # the heading has not moved since the draw
            return 0.5 * going, 0.5 * going
        turned = self.turned + self.direction * wrap_angle(theta_rad - self.theta)
        going = self._survival(turned + ALIGNED_RAD) / self.survived if self.survived > 0 else 0.0
        going = min(1.0, going)
        return (going, 0.0) if self.direction > 0 else (0.0, going)

    def advance(self, theta_rad: float, direction: int) -> None:
        """The turn went on at this step in `direction` (+1 left, −1 right)."""
        if self.direction == 0:
            self.direction = direction
        else:
            self.turned += self.direction * wrap_angle(theta_rad - self.theta)
        self.theta = theta_rad
        self.survived = self._survival(self.turned + ALIGNED_RAD)


class _Deterministic:
    """`action_probability` of a heuristic whose motion is a function of the observations alone: its own
    `motion` runs (advancing its state) and the observed class scores 1 if it is that motion's, else 0."""

    _limits: tuple[float, float]

    def action_probability(self, obs: Observation, observed_class: int) -> float:
        v, w = self.motion(obs)  # type: ignore[attr-defined]
        return 1.0 if motion_class(v, w, *self._limits) == observed_class else 0.0


class Depth:
    """Views of the depth rays by sector of the body frame (the index sets are computed once)."""

    def __init__(
        self, task: TaskInfo, front_half_rad: float = math.radians(15), side_min_rad: float = math.radians(20)
    ):
        angles = np.asarray(task.depth_angles_rad)
        self.max_range_m = task.passive.radius_m
        self._front = np.flatnonzero(np.abs(angles) <= front_half_rad)
        self._right = np.flatnonzero(angles <= -side_min_rad)
        self._left = np.flatnonzero(angles >= side_min_rad)
        self._sin_right = np.abs(np.sin(angles[self._right]))
        self._sin_left = np.abs(np.sin(angles[self._left]))
        if len(self._front) == 0:  # a single ray, or a very narrow fan: the middle ray is the front
            self._front = np.array([len(angles) // 2])

    def front_m(self, obs: Observation) -> float:
        return float(obs.depth_m[self._front].min())

    def nearest_m(self, obs: Observation) -> float:
        return float(obs.depth_m.min())

    def side_m(self, obs: Observation, side: str) -> float | None:
        """Perpendicular distance to the wall on `side` ("left"/"right"), or None if none is seen."""
        idx, sines = (self._right, self._sin_right) if side == "right" else (self._left, self._sin_left)
        if len(idx) == 0:
            return None
        ranges = obs.depth_m[idx]
        hit = ranges < self.max_range_m - 1e-9
        if not hit.any():
            return None
        return float((ranges[hit] * sines[hit]).min())


class ReplayDepth(Depth):
    """A `Depth` over the observations of a replay, each read once: every reading of every observation in
    one array operation, looked up by the observation's identity (it keeps the observations, so no other
    object can take an identity over); any other observation is read as `Depth` reads it. A fit scores
    every step by four heuristics under each K tried, and the sector minima were 40 % of that time."""

    def __init__(self, task: TaskInfo, observations: Sequence[Observation]) -> None:
        super().__init__(task)
        self._observations = tuple(observations)
        self._index = {id(o): i for i, o in enumerate(self._observations)}
        n_rays = len(task.depth_angles_rad)
        rays = np.array([o.depth_m for o in self._observations], dtype=float).reshape(-1, n_rays)
        self._front_m = rays[:, self._front].min(axis=1).tolist() if len(rays) else []
        self._nearest_m = rays.min(axis=1).tolist() if len(rays) else []
        self._side = {"right": self._sides(rays, self._right, self._sin_right)}
        self._side["left"] = self._sides(rays, self._left, self._sin_left)

    def _sides(self, rays: np.ndarray, idx: np.ndarray, sines: np.ndarray) -> list[float | None]:
        if len(idx) == 0 or not len(rays):
            return [None] * len(rays)
        ranges = rays[:, idx]
        hit = ranges < self.max_range_m - 1e-9
        perpendicular = np.where(hit, ranges * sines, np.inf).min(axis=1)
        return [float(v) if h else None for v, h in zip(perpendicular.tolist(), hit.any(axis=1), strict=True)]

    def front_m(self, obs: Observation) -> float:
        i = self._index.get(id(obs))
        return super().front_m(obs) if i is None else self._front_m[i]

    def nearest_m(self, obs: Observation) -> float:
        i = self._index.get(id(obs))
        return super().nearest_m(obs) if i is None else self._nearest_m[i]

    def side_m(self, obs: Observation, side: str) -> float | None:
        i = self._index.get(id(obs))
        return super().side_m(obs, side) if i is None else self._side[side][i]


class Explorer(Protocol):
    mode: str

    def restart(self, obs: Observation) -> None: ...

    def motion(self, obs: Observation) -> tuple[float, float]: ...


# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class WallFollowParams:
    side: str = "right"
    wall_distance_m: float = 0.45  # centre to wall; under fog the −45° ray must still reach it (< 0.7 m)
    front_clear_m: float = 0.5  # closer than this ahead: turn away from the wall
    speed_frac: float = 0.8
    turn_gain: float = 3.0  # ω per metre of distance error
    curl_turns: float = 0.75  # a lost wall: curl toward its side on a circle of radius wall_distance_m for
    # this many turns (round the end of a wall, a door post), then drive straight to find another wall
    follow_range_m: float = 0.9  # a wall farther than this on the side is not followed (it is lost)
    leave_after_turns: float = 1.0  # turned this many times round toward the wall: an island, leave it
    leave_m: float = 1.5  # how far to drive straight away from an island before following again

    def __post_init__(self) -> None:
        for name in ("follow_range_m", "leave_after_turns", "leave_m"):
            if not (math.isfinite(getattr(self, name)) and getattr(self, name) > 0):
                raise ValueError(f"{type(self).__name__}.{name} must be > 0, got {getattr(self, name)!r}")


class WallFollow(_Deterministic):
    """π1: follow the wall on `side` at `wall_distance_m`.

    With the wall in the side rays within `follow_range_m`, steer on its distance. With a wall ahead, turn
    away on the spot. When the wall is lost, curl toward its side on a circle of the set distance (this
    goes round the end of a wall); if nothing turns up within `curl_turns` turns, the agent is in open
    space and circling would never end, so it drives straight until it meets something and puts that on
    its side.

    Three ways the follower would circle for ever, and what it does instead:

    - A wall seen far off on the side (clear S_P reaches 5 m) is not steered at: the turn it asks for is
      the full turn rate, a 0.27 m circle at full speed that never gets nearer the wall. Beyond
      `follow_range_m` the wall counts as lost.
    - An obstacle that stands free (a pillar, a box) has no end: following it goes round it for ever. The
      follower counts the net angle it has turned toward its wall side since it began following; inside a
      room that angle stays below half a turn (corners turn it away from the wall, door posts toward it),
      going round a free obstacle adds a full turn per lap. After `leave_after_turns` turns it turns away
      from the obstacle and drives straight for `leave_m` (or until blocked ahead), then follows again.
    - A room whose way out is narrower than twice the distance kept from walls: following its inside goes
      round it for ever, a net full turn *away* from the wall side per lap. After `leave_after_turns` such
      turns the follower halves that distance (down to the body radius + 0.1 m) and keeps following, so
      the next lap passes the way out; the set distance is back once the wall is lost in open space.
    """

    mode = "wall-follow"

    def __init__(
        self, task: TaskInfo, params: WallFollowParams | None = None, *, depth: Depth | None = None
    ) -> None:
        self.p = params or WallFollowParams()
        if self.p.side not in ("left", "right"):
            raise ValueError(f"WallFollowParams.side must be 'left' or 'right', got {self.p.side!r}")
        self._depth = depth or Depth(task)
        self._v = self.p.speed_frac * task.agent.max_speed_mps
        self._w_max = task.agent.max_turn_rate_radps
        self._toward = -1.0 if self.p.side == "right" else 1.0  # sign of ω that turns toward the wall
        self._curl_w = min(self._w_max, self._v / self.p.wall_distance_m)
        self._curl_steps = int(self.p.curl_turns * 2.0 * math.pi / self._curl_w / task.dt_s)
        self._leave_steps_total = max(1, round(self.p.leave_m / self._v / task.dt_s))
        self._lost_steps = 0
        self._wound_rad = 0.0  # net angle turned toward the wall side since following began
        self._theta: float | None = None  # heading at the last call
        self._leave_goal: float | None = None  # leaving an island: the heading to turn to first
        self._leave_steps = 0  # leaving an island: straight steps left
        self._limits = (task.agent.max_speed_mps, self._w_max)
        self._distance_m = self.p.wall_distance_m  # kept from the wall (halved after a lap inside a room)
        self._min_distance_m = min(self.p.wall_distance_m, task.agent.radius_m + 0.1)

    def restart(self, obs: Observation) -> None:
        self._lost_steps = self._curl_steps  # no wall followed yet: look for one straight ahead
        self._wound_rad, self._theta = 0.0, None
        self._leave_goal, self._leave_steps = None, 0
        self._distance_m = self.p.wall_distance_m

    def motion(self, obs: Observation) -> tuple[float, float]:
        p, d = self.p, self._depth
        theta = obs.pose[2]
        if self._theta is not None:
            self._wound_rad += self._toward * wrap_angle(theta - self._theta)
        self._theta = theta
        away = -self._toward * self._w_max
        if self._wound_rad <= -p.leave_after_turns * 2.0 * math.pi:
            # Round the inside of a room (a net turn away from the wall side): its way out is narrower
            # than twice the distance kept from walls (lab-3's left compartment, 0.78 m at its exit,
            # looped 198 s at 0.45 m). Follow closer, halving the distance down to the body's clearance.
            self._wound_rad = 0.0
            self._distance_m = max(self._min_distance_m, self._distance_m / 2.0)
        if self._wound_rad >= p.leave_after_turns * 2.0 * math.pi:  # round a free obstacle: leave it
            self._wound_rad = 0.0
            self._leave_goal = wrap_angle(theta - self._toward * math.pi / 2)
            self._leave_steps = self._leave_steps_total
        if self._leave_goal is not None:
            error = wrap_angle(self._leave_goal - theta)
            if abs(error) > ALIGNED_RAD:
                return 0.0, max(-self._w_max, min(self._w_max, 3.0 * error))
            self._leave_goal = None
        blocked = d.front_m(obs) < p.front_clear_m
        if self._leave_steps > 0 and not blocked:
            self._leave_steps -= 1
            self._wound_rad = 0.0
            self._lost_steps = self._curl_steps  # then look for a wall straight ahead, not by curling back
            return self._v, 0.0
        self._leave_steps = 0
        if obs.contact and blocked:
            return -0.2 * self._v, away  # pinned: back off while turning away
        if blocked:
            return 0.1 * self._v, away
        side = d.side_m(obs, p.side)
        if side is not None and side > p.follow_range_m:
            side = None
        if side is None:
            self._lost_steps += 1
            if self._lost_steps <= self._curl_steps:
                return self._v, self._toward * self._curl_w
            self._wound_rad = 0.0  # in open space: whatever comes next is another obstacle
            self._distance_m = p.wall_distance_m
            return self._v, 0.0
        self._lost_steps = 0
        error = side - self._distance_m  # > 0: too far, turn toward the wall
        w = max(-self._w_max, min(self._w_max, self._toward * p.turn_gain * error))
        return self._v, w


# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class AreaCoverageParams:
    lane_m: float = 1.2  # distance between sweep lanes (S_P under fog sees ~0.7 m to either side of a lane)
    front_clear_m: float = 0.5
    speed_frac: float = 0.9
    heading_gain: float = 3.0
    max_lane_steps: int = 400  # a lane longer than this (40 s) is ended as if blocked
    short_lane_m: float = (
        0.5  # two lanes in a row shorter than this: the area is swept along ψ, turn ψ by 90°
    )


class AreaCoverage(_Deterministic):
    """π2: boustrophedon sweeps on odometry: lanes along ψ; when blocked turn 90°, shift a lane, turn 90°.

    In a dead end every lane is blocked at once and the U-turns would go on forever; after two short lanes
    in a row the sweep axis ψ turns by 90° instead. Likewise when the shift to the next lane is blocked at
    once: there is no next lane on that side, so the sweep turns by 90° rather than retracing its lane.
    """

    mode = "area-coverage"

    def __init__(
        self, task: TaskInfo, params: AreaCoverageParams | None = None, *, depth: Depth | None = None
    ) -> None:
        self.p = params or AreaCoverageParams()
        self._depth = depth or Depth(task)
        self._v = self.p.speed_frac * task.agent.max_speed_mps
        self._w_max = task.agent.max_turn_rate_radps
        self._phase = "sweep"
        self._psi = 0.0
        self._turn = 1.0
        self._goal = 0.0
        self._shift_from: tuple[float, float] = (0.0, 0.0)
        self._lane_from: tuple[float, float] = (0.0, 0.0)
        self._lane_steps = 0
        self._short_lanes = 0
        self._limits = (task.agent.max_speed_mps, self._w_max)

    @property
    def carry(self) -> float:
        """The part of the state that `restart` keeps: the side of the next U-turn (±1). A fitter that
        restarts the heuristic must know it (AdaptiveSwitch's AreaCoverage resumes with the last run's)."""
        return self._turn

    @carry.setter
    def carry(self, side: float) -> None:
        self._turn = side

    def restart(self, obs: Observation) -> None:
        self._phase = "sweep"
        self._psi = obs.pose[2]  # sweep along the heading it has now
        self._lane_steps = 0
        self._short_lanes = 0
        self._lane_from = (obs.pose[0], obs.pose[1])

    def _steer(self, theta: float, goal: float) -> float:
        return max(-self._w_max, min(self._w_max, self.p.heading_gain * wrap_angle(goal - theta)))

    def motion(self, obs: Observation) -> tuple[float, float]:
        p, d = self.p, self._depth
        x, y, theta = obs.pose
        blocked = d.front_m(obs) < p.front_clear_m
        if self._phase == "sweep":
            self._lane_steps += 1
            if blocked or self._lane_steps > p.max_lane_steps:
                lane = math.hypot(x - self._lane_from[0], y - self._lane_from[1])
                self._short_lanes = self._short_lanes + 1 if lane < p.short_lane_m else 0
                if self._short_lanes >= 2:  # a dead end: sweep across instead
                    self._short_lanes = 0
                    self._phase, self._goal = "turn-2", wrap_angle(self._psi + math.pi / 2)
                else:
                    self._phase, self._goal = "turn-1", wrap_angle(self._psi + self._turn * math.pi / 2)
            else:
                return self._v, self._steer(theta, self._psi)
        if self._phase == "turn-1":
            if abs(wrap_angle(self._goal - theta)) < 0.05:
                self._phase, self._shift_from = "shift", (x, y)
            else:
                return 0.0, self._steer(theta, self._goal)
        if self._phase == "shift":
            moved = math.hypot(x - self._shift_from[0], y - self._shift_from[1])
            if blocked and moved < p.short_lane_m:
                # No room for the next lane on this side (else the same lane would be driven back and forth
                # forever): sweep across the old lanes, away from the blocked side.
                self._short_lanes = 0
                self._phase, self._goal = "turn-2", wrap_angle(self._goal + math.pi)
            elif moved >= p.lane_m or blocked:
                self._phase, self._goal = "turn-2", wrap_angle(self._psi + math.pi)
            else:
                return self._v, self._steer(theta, self._goal)
        # turn-2: face back along the opposite lane direction, then sweep it
        if abs(wrap_angle(self._goal - theta)) < 0.05:
            self._phase, self._psi, self._turn, self._lane_steps = "sweep", self._goal, -self._turn, 0
            self._lane_from = (x, y)
            return self._v, 0.0
        return 0.0, self._steer(theta, self._goal)


# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RandomWalkParams:
    mean_leg_s: float = 6.0  # straight legs last Exp(mean) seconds
    front_clear_m: float = 0.5
    speed_frac: float = 0.9
    heading_gain: float = 3.0


class RandomWalk:
    """π3: turn to a uniformly random heading, drive straight for an exponential time or until blocked."""

    mode = "random-walk"

    def __init__(
        self,
        task: TaskInfo,
        params: RandomWalkParams | None = None,
        *,
        rng: np.random.Generator | None = None,
        depth: Depth | None = None,
    ) -> None:
        self.p = params or RandomWalkParams()
        self._depth = depth or Depth(task)
        self._dt = task.dt_s
        self._v = self.p.speed_frac * task.agent.max_speed_mps
        self._w_max = task.agent.max_turn_rate_radps
        self.rng = rng or np.random.default_rng(0)
        self._goal = 0.0
        self._leg_steps = 0
        self._turning = False
        self._limits = (task.agent.max_speed_mps, self._w_max)
        # the likelihood's view of the state (`class_probabilities`), fed by the observed actions
        self._lk_turn: _TurnDraw | None = None
        self._lk_goal = 0.0
        self._lk_leg_calls = 0

    def restart(self, obs: Observation) -> None:
        self._new_leg(obs.pose[2])
        self._lk_new_leg(obs.pose[2])

    def _new_leg(self, theta: float) -> None:
        self._goal = wrap_angle(theta + float(self.rng.uniform(-math.pi, math.pi)))
        self._leg_steps = max(1, int(self.rng.exponential(self.p.mean_leg_s) / self._dt))
        self._turning = True

    def _blocked(self, obs: Observation) -> bool:
        return self._depth.front_m(obs) < self.p.front_clear_m

    def _steer(self, theta: float, goal: float) -> float:
        return max(-self._w_max, min(self._w_max, self.p.heading_gain * wrap_angle(goal - theta)))

    def motion(self, obs: Observation) -> tuple[float, float]:
        theta = obs.pose[2]
        if self._turning:
            err = wrap_angle(self._goal - theta)
            if abs(err) > ALIGNED_RAD:
                return 0.0, self._steer(theta, self._goal)
            self._turning = False
        self._leg_steps -= 1
        if self._blocked(obs) or self._leg_steps <= 0:
            self._new_leg(theta)
            return 0.0, 0.0
        return self._v, self._steer(theta, self._goal)

    # --- likelihood (see the module docstring) ----------------------------------------------------
    def _lk_new_leg(self, theta: float) -> None:
        self._lk_turn = _TurnDraw(0.0, math.pi, theta)  # goal = θ + u, u ~ U(−π, π): |u| ~ U(0, π)
        self._lk_leg_calls = 0

    def _leg_end_probability(self, obs: Observation) -> float:
        """P(this leg call ends the leg): blocked, or the drawn leg length max(1, ⌊X/dt⌋), X ~ Exp(mean),
        is reached — a hazard of 1 − e^(−2dt/mean) at the first call, 1 − e^(−dt/mean) after."""
        if self._blocked(obs):
            return 1.0
        first = self._lk_leg_calls == 0
        return 1.0 - math.exp(-(2.0 if first else 1.0) * self._dt / self.p.mean_leg_s)

    def class_probabilities(self, obs: Observation) -> np.ndarray:
        """P(class of the next motion) over `MOTION_CLASSES`, given the state the observed actions imply."""
        q = np.zeros(len(MOTION_CLASSES))
        theta = obs.pose[2]
        ended, goal = 1.0, self._lk_goal
        if self._lk_turn is not None:
            left, right = self._lk_turn.step(theta)
            q[SPIN_LEFT], q[SPIN_RIGHT] = left, right
            ended, goal = 1.0 - left - right, theta  # a turn ending here had its goal (about) here
        if ended > 0:
            p_end = self._leg_end_probability(obs)
            q[STILL] += ended * p_end
            q[motion_class(self._v, self._steer(theta, goal), *self._limits)] += ended * (1.0 - p_end)
        return q

    def observe_class(self, obs: Observation, observed_class: int) -> None:
        """Advance the likelihood's state as if the heuristic had issued a motion of `observed_class`."""
        theta = obs.pose[2]
        spin = {SPIN_LEFT: 1, SPIN_RIGHT: -1}.get(observed_class)
        if self._lk_turn is not None:
            if spin is not None:
                self._lk_turn.advance(theta, spin)
                return
            self._lk_turn, self._lk_goal = None, theta
        elif spin is not None:  # a turn without a leg end before it (probability 0): follow it anyway
            self._lk_new_leg(theta)
            assert self._lk_turn is not None
            self._lk_turn.advance(theta, spin)
            return
        if observed_class == STILL:
            self._lk_new_leg(theta)
        else:
            self._lk_leg_calls += 1

    def action_probability(self, obs: Observation, observed_class: int) -> float:
        p = float(self.class_probabilities(obs)[observed_class])
        self.observe_class(obs, observed_class)
        return p


# ------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class ForwardParams:
    turn_probability: float = 0.02  # per step, the chance to start a turn in open space
    turn_range_deg: tuple[float, float] = (30.0, 120.0)  # magnitude of a turn
    front_clear_m: float = 0.5
    speed_frac: float = 0.9
    heading_gain: float = 3.0


class ForwardMotion:
    """ForwardExplore's motion: forward with high probability, a random turn with small probability or
    whenever an obstacle is ahead."""

    mode = "forward"

    def __init__(
        self,
        task: TaskInfo,
        params: ForwardParams | None = None,
        *,
        rng: np.random.Generator | None = None,
        depth: Depth | None = None,
    ) -> None:
        self.p = params or ForwardParams()
        self._depth = depth or Depth(task)
        self._v = self.p.speed_frac * task.agent.max_speed_mps
        self._w_max = task.agent.max_turn_rate_radps
        self.rng = rng or np.random.default_rng(0)
        self._goal: float | None = None
        self._limits = (task.agent.max_speed_mps, self._w_max)
        self._lk_turn: _TurnDraw | None = None  # the likelihood's view of the state

    def restart(self, obs: Observation) -> None:
        self._goal = None
        self._lk_turn = None

    def _start_turn(self, theta: float) -> None:
        lo, hi = self.p.turn_range_deg
        self._goal = wrap_angle(
            theta + float(self.rng.choice([-1.0, 1.0])) * math.radians(float(self.rng.uniform(lo, hi)))
        )

    def _blocked(self, obs: Observation) -> bool:
        return self._depth.front_m(obs) < self.p.front_clear_m

    def motion(self, obs: Observation) -> tuple[float, float]:
        theta = obs.pose[2]
        if self._goal is not None:
            err = wrap_angle(self._goal - theta)
            if abs(err) > ALIGNED_RAD:
                return 0.0, max(-self._w_max, min(self._w_max, self.p.heading_gain * err))
            self._goal = None
        if self._blocked(obs) or self.rng.random() < self.p.turn_probability:
            self._start_turn(theta)
            return 0.0, 0.0
        return self._v, 0.0

    # --- likelihood (see the module docstring) ----------------------------------------------------
    def class_probabilities(self, obs: Observation) -> np.ndarray:
        """P(class of the next motion) over `MOTION_CLASSES`, given the state the observed actions imply."""
        q = np.zeros(len(MOTION_CLASSES))
        ended = 1.0
        if self._lk_turn is not None:
            left, right = self._lk_turn.step(obs.pose[2])
            q[SPIN_LEFT], q[SPIN_RIGHT] = left, right
            ended = 1.0 - left - right
        if ended > 0:
            p_turn = 1.0 if self._blocked(obs) else self.p.turn_probability
            q[STILL] += ended * p_turn
            q[motion_class(self._v, 0.0, *self._limits)] += ended * (1.0 - p_turn)
        return q

    def observe_class(self, obs: Observation, observed_class: int) -> None:
        """Advance the likelihood's state as if the heuristic had issued a motion of `observed_class`."""
        theta = obs.pose[2]
        spin = {SPIN_LEFT: 1, SPIN_RIGHT: -1}.get(observed_class)
        if spin is not None:
            if self._lk_turn is None:  # a turn that did not start with a stop (probability 0): follow it
                self._lk_turn = self._new_turn_draw(theta)
            self._lk_turn.advance(theta, spin)
        elif observed_class == STILL:
            self._lk_turn = self._new_turn_draw(theta)
        else:
            self._lk_turn = None

    def _new_turn_draw(self, theta: float) -> _TurnDraw:
        lo, hi = self.p.turn_range_deg
        return _TurnDraw(math.radians(lo), math.radians(hi), theta)

    def action_probability(self, obs: Observation, observed_class: int) -> float:
        p = float(self.class_probabilities(obs)[observed_class])
        self.observe_class(obs, observed_class)
        return p


# ------------------------------------------------------------------------------------------------
class Greedy:
    """A standalone strategy: π_I, else π_P toward the nearest visible target, else one explorer."""

    def __init__(self, name: str, explorer_factory: Any, params: TargetPolicyFields) -> None:
        self.name = name
        self._factory = explorer_factory
        self._params_obj = params
        self._explorer: Explorer | None = None
        self._exploring = False

    @property
    def params(self) -> dict[str, Any]:
        return params_to_dict(self._params_obj)

    @property
    def explorer(self) -> Explorer | None:
        """The heuristic of this episode (after `reset`): the fitter scores actions with it."""
        return self._explorer

    @property
    def targets(self) -> GreedyTargets:
        return self._targets

    def reset(self, *, task: TaskInfo, seed: int) -> None:
        self._targets = self._params_obj.greedy_targets(task)
        self._explorer = self._factory(task, np.random.default_rng(seed))
        self._exploring = False

    def act(self, obs: Observation) -> Action:
        greedy = self._targets.action(obs)
        if greedy is not None:
            self._exploring = False
            return greedy
        assert self._explorer is not None
        if not self._exploring:
            self._explorer.restart(obs)
            self._exploring = True
        v, w = self._explorer.motion(obs)
        return Action(v, w, mode=self._explorer.mode)


# Parameter classes of the standalone strategies: the heuristic's fields plus the target policies'.


@dataclass(frozen=True)
class WallFollowStrategyParams(WallFollowParams, TargetPolicyFields):
    pass


@dataclass(frozen=True)
class AreaCoverageStrategyParams(AreaCoverageParams, TargetPolicyFields):
    pass


@dataclass(frozen=True)
class RandomWalkStrategyParams(RandomWalkParams, TargetPolicyFields):
    pass


@dataclass(frozen=True)
class ForwardExploreParams(ForwardParams, TargetPolicyFields):
    pass


def _fields(cls: type, params: Any) -> Any:
    """The heuristic's own parameters out of a strategy's (which extend them)."""
    return cls(**{f.name: getattr(params, f.name) for f in dataclasses.fields(cls)})


def wall_follow_strategy(params: WallFollowStrategyParams | None = None) -> Greedy:
    p = params or WallFollowStrategyParams()
    return Greedy("wall-follow", lambda task, rng: WallFollow(task, _fields(WallFollowParams, p)), p)


def area_coverage_strategy(params: AreaCoverageStrategyParams | None = None) -> Greedy:
    p = params or AreaCoverageStrategyParams()
    return Greedy("area-coverage", lambda task, rng: AreaCoverage(task, _fields(AreaCoverageParams, p)), p)


def random_walk_strategy(params: RandomWalkStrategyParams | None = None) -> Greedy:
    p = params or RandomWalkStrategyParams()
    return Greedy(
        "random-walk",
        lambda task, rng: RandomWalk(task, _fields(RandomWalkParams, p), rng=rng),
        p,
    )


def forward_explore_strategy(params: ForwardExploreParams | None = None) -> Greedy:
    p = params or ForwardExploreParams()
    return Greedy(
        "forward-explore",
        lambda task, rng: ForwardMotion(task, _fields(ForwardParams, p), rng=rng),
        p,
    )
