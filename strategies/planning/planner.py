"""The optimizing planners of §Money (robots): `prm`, `cells`, their `-explore` variants, and the greedy
read-everything agent they are compared with.

Each planner re-plans on its obstacle map — `Observation.obstacle_map` in known-map mode, else an
occupancy grid built from the depth rays (`strategies.frontier.OccupancyGrid`) — and reads only the
`Observation` and the `TaskInfo`. A plan is made in four steps:

1. free space for the body's centre (body radius + `margin_m`) and a roadmap on it (PRM or cells,
   `strategies.planning.roadmap`);
2. for every detected, unclassified, not given-up target, observation candidates (poses within S_I's
   radius, facing it, with line of sight), joined to the roadmap; Dijkstra from the agent picks each
   target's nearest candidate, Dijkstra from those gives the target-to-target lengths;
3. v_i(k) from the compiled tables (`values.information_value_matrix`, given what was revealed);
4. the budgeted choice (`budget.solve_budget`, CP-SAT, warm-started from the last plan, capped at
   `replan_time_limit_s` of deterministic time so a run repeats itself exactly): the visiting order and
   k_i per target, maximising ω_B Σ v_i(k_i) − ω_D D − ω_J Σ k_i with Σ k_i ≤ R − J.

Each step (`act`):

| priority | when | does | `mode` |
|---|---|---|---|
| 1 | R − J = 0, a detected target unclassified | classify it (nothing more to learn) | `plan-classify` |
| 2 | the current target is read as planned (or none is left) | classify: argmax posterior | `plan-classify` |
| 3 | the current target is in S_I | stand still, observe its next feature | `plan-read` |
| 4 | a plan has a current target | follow the (shortcut) path to its pose, face it | `plan-go` |
| 5 | nothing planned (faithful variant) | one full turn in place (S_P is a 90° sector), | `plan-scan` |
|   |   | then stand still until there is something to plan | `plan-wait` |
| 5 | nothing planned, `-explore` variant (not in the paper) | go to the nearest frontier | `plan-explore` |
| 6 | `-explore`, no frontier left, a detected target left | plan given-up ones again, | `plan-classify` |
|   |   | then classify at the posterior, one a step | |
| 7 | `-explore`, no frontier left, none detected left | wander (new heading when blocked) | `plan-wander` |

Re-planning happens when a target is first detected (at most every `min_replan_steps`, and never while
reading a target), when the plan is done, on a new contact, when the depth rays show the way ahead shut
(the agent first backs off `backoff_steps`: the way it came is free) and when it makes no progress toward
the current target's pose (`stuck_m` in `stuck_steps`, timed per target across re-plans). Speed drops
with the free distance ahead (`slow_gap_m`, `stop_gap_m`). A target whose pose was not reached, or that
was not in S_I once there, `give_up_after` times is left out of later plans. Targets the plan skips
(k_i = 0) stay unclassified unless the budget runs out (priority 1), when classifying at the current
posterior is all that is left.

The paper's planners have no plan without a detected target; they are given nothing else to do
(priority 5, faithful). The paper says so of them under fog: they "face difficulties in moving and
classifying targets, because of the lack of prior information", where the heuristics "are able to explore
the workspace even when no targets were visible" (§Fog pressure). What S_P can give them from where they
stand is one full turn's view, so they turn once (measured from the poses, so a turn blocked by a contact
does not count) and then stand still (`plan-wait`): a second turn on one spot would see nothing the first
did not, and a robot spinning for the rest of an episode is not what the paper describes. The turn is
counted per place: once a plan has taken them more than a body radius away, they turn once more there. (A
false alarm under fog, planned for a step and dropped, used to start the turn again on the same spot: 15
full turns in lab-1.)

The exploring variants treat a frontier goal they make no progress toward (`stuck_m` in `stuck_steps`: a
gap the rays see through but the body does not fit) as Yamauchi does, banned within
`explore_ban_radius_m`, and look for the frontier again only every `explore_replan_steps` once none is
left. Without these they stood at such a gap, or turned in place searching the whole map for a frontier at
every step, with a target left (153 s of spinning in one run). With no frontier left, exploring can find
nothing more; a target the plan skips or gave up is classified at its posterior then (it costs nothing: J
does not change), after one more plan for the given-up ones from where the agent now is. Readings made
here where the paper is silent: one observation pose per target (the nearest reachable candidate); D in
the objective is the roadmap length, while the agent drives the path shortcut where segments are free; the
default weights are `BudgetInstance`'s (ω_B = 1 per bit, ω_D = 0.01 per metre, ω_J = 0.01 per feature; see
its docstring for why). On the online map unknown cells count as free (optimistic), and the roadmap is
rebuilt at a re-plan when new walls were seen. The PRM's samples are seeded by the episode's seed (or
`roadmap_seed`), so a run repeats itself.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

# The solver is loaded with the strategy, not at its first re-plan: importing OR-Tools costs ~0.3 s and
# reads data files (pandas' time zones), neither of which belongs in the middle of an episode.
from ortools.sat.python import cp_model  # noqa: F401

from sim.interface import Action, Classify, Observation, Observe, TaskInfo
from strategies.frontier import FrontierExplore, FrontierParams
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
from strategies.occupancy import OCCUPIED, UNKNOWN, OccupancyGrid
from strategies.params import check_fields, params_to_dict
from strategies.planning import roadmap as rm
from strategies.planning.budget import BudgetInstance, BudgetPlan, solve_budget
from strategies.planning.values import information_value_matrix
from strategies.targets import TargetInteraction

_DEFAULT_WEIGHTS = {f.name: f.default for f in dataclasses.fields(BudgetInstance) if f.name.startswith("w_")}


@dataclass(frozen=True)
class PlannerParams:
    w_B: float = _DEFAULT_WEIGHTS["w_B"]  # per bit
    w_D: float = _DEFAULT_WEIGHTS["w_D"]  # per metre
    w_J: float = _DEFAULT_WEIGHTS["w_J"]  # per feature
    # roadmap
    n_samples: int = 500  # PRM samples
    k_neighbors: int = 10  # PRM: edges to the k nearest samples (and query points to as many)
    margin_m: float = 0.1  # clearance beyond the body radius (room for the follower to cut corners)
    roadmap_seed: int = -1  # seed of the PRM samples; -1: the episode's seed
    observe_radius_fracs: tuple[float, ...] = (0.45, 0.7)  # candidate rings, × S_I's radius
    observe_angles: int = 8  # candidates per ring
    # the budgeted choice
    replan_time_limit_s: float = 0.5  # CP-SAT deterministic-time cap of one re-plan
    replan_workers: int = 1
    min_replan_steps: int = 10
    # online map (no known map)
    cell_m: float = 0.1
    grid_side_m: float = 50.0
    # motion
    speed_frac: float = 1.0
    turn_gain: float = 2.5
    lookahead_m: float = 0.3
    turn_in_place_rad: float = 0.8
    face_tolerance_rad: float = 0.15
    stop_gap_m: float = 0.05  # no forward motion when the corridor ahead (depth rays) is this clear or less
    slow_gap_m: float = 0.5  # full speed only beyond this free distance ahead
    waypoint_reached_m: float = 0.15
    stuck_steps: int = 40
    stuck_m: float = 0.1
    give_up_after: int = 2
    backoff_steps: int = 5  # reverse this many steps when the way ahead is shut
    backoff_speed_frac: float = 0.3
    explore_replan_steps: int = 40
    explore_ban_radius_m: float = 0.5  # a frontier goal not reached (no progress): banned within this

    def __post_init__(self) -> None:
        check_fields(self, "PlannerParams", ("w_B", "w_D", "w_J", "margin_m"), lambda v: v >= 0, ">= 0")
        positive = ("replan_time_limit_s", "cell_m", "grid_side_m", "lookahead_m", "waypoint_reached_m")
        check_fields(self, "PlannerParams", (*positive, "explore_ban_radius_m"), lambda v: v > 0, "> 0")
        counts = ("n_samples", "k_neighbors", "observe_angles", "replan_workers", "min_replan_steps")
        counts += ("stuck_steps", "give_up_after", "backoff_steps", "explore_replan_steps")
        check_fields(self, "PlannerParams", counts, lambda v: v >= 1, ">= 1")
        if not self.observe_radius_fracs or not all(0 < f <= 1 for f in self.observe_radius_fracs):
            raise ValueError(
                "PlannerParams.observe_radius_fracs must be fractions in (0, 1], "
                f"got {self.observe_radius_fracs!r}"
            )
        check_stop_gaps("PlannerParams", self)
        if not 0 < self.speed_frac <= 1:
            raise ValueError(f"PlannerParams.speed_frac must be in (0, 1], got {self.speed_frac!r}")


@dataclass(frozen=True)
class PlanStep:
    target_id: str
    reads: int  # features to read there (k_i ≥ 1)
    pose_m: tuple[float, float]  # where to stand


class RoadmapPlanner:
    """A §Money planner on a PRM (`kind="prm"`) or a cell decomposition (`kind="cells"`); with
    `explore=True` it explores by frontier while it has nothing to plan (see the module docstring)."""

    def __init__(self, params: PlannerParams | None = None, *, kind: str = "prm", explore: bool = False):
        if kind not in ("prm", "cells"):
            raise ValueError(f"roadmap kind must be 'prm' or 'cells', got {kind!r}")
        self._p = params or PlannerParams()
        self.kind = kind
        self.explore = explore
        self.name = kind + ("-explore" if explore else "")

    @property
    def params(self) -> dict[str, Any]:
        return params_to_dict(self._p)

    # --------------------------------------------------------------------------------------------
    def reset(self, *, task: TaskInfo, seed: int) -> None:
        p = self._p
        self._task = task
        self._seed = seed if p.roadmap_seed < 0 else p.roadmap_seed
        self._interaction = TargetInteraction(task)  # for its posterior only
        self._classes = task.model.class_variable.values
        self._n_features = task.model.n_features
        self._v_max = p.speed_frac * task.agent.max_speed_mps
        self._w_max = task.agent.max_turn_rate_radps
        self._clearance_m = task.agent.radius_m + p.margin_m
        self._angles = np.asarray(task.depth_angles_rad, dtype=float)
        self._corridor = Corridor(task)
        self._drive = Drive.of(p, self._v_max, self._w_max)
        self._backoff = Backoff(p.backoff_steps, p.backoff_speed_frac * self._v_max)
        self._front_gap_m = math.inf
        self.grid_: OccupancyGrid | None = None  # online map (and frontiers), made at the first observation
        self._free: rm.FreeSpace | None = None
        self._grid_free: rm.GridFreeSpace | None = None  # the online map's free space, built incrementally
        self._roadmap: rm.Roadmap | None = None
        self._map_dirty = True
        self.targets_: dict[str, tuple[float, float]] = {}  # detected target → position (pose frame)
        self._failures: dict[str, int] = {}
        self.plan_: list[PlanStep] = []
        self._last_plan: BudgetPlan | None = None
        self.plan_status_: list[tuple[int, str, float]] = []  # (k, status, gap) of each re-plan
        self._path: list[tuple[float, float]] = []
        self._path_i = 0
        self._replan = True
        self._last_replan_k = -(10**9)
        self._in_contact = False
        self._progress = Progress(p.stuck_steps, p.stuck_m)  # toward the current target's pose
        self._leg_target: str | None = None
        self._explore_k = -(10**9)
        self._explore_progress = Progress(p.stuck_steps, p.stuck_m, k=-(10**9))  # toward a frontier
        self._explore_last_k = -(10**9)  # the last step spent exploring
        self._no_frontier = False  # the last frontier search found none
        self._forgiven = False  # given-up targets planned once more since the frontiers ran out
        self._wander = Wander(np.random.default_rng(seed), p.stop_gap_m + 0.1, task.agent.radius_m)
        self._scan_last: tuple[int, float] = (-(10**9), 0.0)  # (k, heading) of the last idle step
        self._scan_at = (math.inf, math.inf)  # where the current scan began
        self._scanned_rad = 0.0  # turned in place there while idle

    # --------------------------------------------------------------------------------------------
    def act(self, obs: Observation) -> Action:
        x, y, _ = obs.pose
        self._sense(obs)
        contact_onset = obs.contact and not self._in_contact
        self._in_contact = obs.contact

        # 1. Budget spent: classify what is detected and unclassified, one a step.
        if obs.budget_left == 0:
            for tid in sorted(self.targets_):
                if tid not in obs.classified:
                    self.plan_ = [s for s in self.plan_ if s.target_id != tid]
                    return Action(0.0, 0.0, self._classify(obs, tid), mode="plan-classify")

        current = self._current(obs)
        if current is not None:
            revealed = obs.revealed.get(current.target_id, ())
            left = self._n_features - len(revealed)
            last = obs.last_outcome
            refused = (
                last is not None
                and not last.accepted
                and last.kind == "observe"
                and last.target_id == current.target_id
                and last.code != "not_in_active_view"
            )
            # 2. Read as planned (or nothing left to read): classify.
            if len(revealed) >= current.reads or left == 0 or refused:
                self.plan_.pop(0)
                self._replan = self._replan or not self.plan_  # the plan is done: plan again
                self._start_leg(obs)
                return Action(0.0, 0.0, self._classify(obs, current.target_id), mode="plan-classify")
            # 3. In S_I: read.
            if any(v.id == current.target_id and v.in_active for v in obs.visible):
                return Action(0.0, 0.0, Observe(current.target_id), mode="plan-read")

        self._stuck(x, y, obs.k)
        if contact_onset:
            self._replan = True
        if self._replan and obs.k - self._last_replan_k >= self._p.min_replan_steps:
            self._make_plan(obs)
            current = self._current(obs)
        if current is None:
            return self._idle(obs)
        return self._go(obs, current)

    # sensing --------------------------------------------------------------------------------------
    def _sense(self, obs: Observation) -> None:
        x, y, theta = obs.pose
        self._front_gap_m = self._corridor.free_m(obs.depth_m)
        for v in obs.visible:
            pos = (
                x + v.range_m * math.cos(theta + v.bearing_rad),
                y + v.range_m * math.sin(theta + v.bearing_rad),
            )
            if v.id not in self.targets_ and v.id not in obs.classified:
                self._replan = True
            self.targets_[v.id] = pos
        if self._task.known_map and obs.obstacle_map is not None:
            if self._free is None:
                self._free = rm.free_space_from_polygons(obs.obstacle_map, self._clearance_m)
                self._map_dirty = True
            if not self.explore:
                return
        p = self._p
        if self.grid_ is None:
            self.grid_ = OccupancyGrid(
                cell_m=p.cell_m,
                side_m=p.grid_side_m,
                body_radius_m=self._task.agent.radius_m,
                clearance_m=p.margin_m,
                origin_m=(x, y),
            )
        new_walls = self.grid_.scan(obs.pose, self._angles, obs.depth_m, self._task.passive.radius_m)
        if new_walls > 0 and not self._task.known_map:
            self._map_dirty = True

    def _free_space(self) -> rm.FreeSpace:
        if self._task.known_map and self._free is not None:
            return self._free
        g = self.grid_
        if self._grid_free is None:  # made once: it carries the last build over to the next re-plan
            half = 0.5 * g.n * g.cell_m
            self._grid_free = rm.GridFreeSpace(
                cell_m=g.cell_m,
                corner_m=(g.origin_m[0] - half, g.origin_m[1] - half),
                occupied=OCCUPIED,
                unknown=UNKNOWN,
                clearance_m=self._clearance_m,
            )
        return self._grid_free.build(g.states())

    # planning -------------------------------------------------------------------------------------
    def _current(self, obs: Observation) -> PlanStep | None:
        while self.plan_ and self.plan_[0].target_id in obs.classified:
            self.plan_.pop(0)
            self._path = []
        return self.plan_[0] if self.plan_ else None

    def _make_plan(self, obs: Observation) -> None:
        p = self._p
        self._replan = False
        self._last_replan_k = obs.k
        x, y, _ = obs.pose
        todo = [
            t
            for t in sorted(self.targets_)
            if t not in obs.classified
            and self._failures.get(t, 0) < p.give_up_after
            and len(obs.revealed.get(t, ())) < self._n_features
        ]
        self.plan_ = []
        self._path = []
        if not todo:
            return
        if self._map_dirty or self._roadmap is None:
            self._free = self._free_space()
            if self.kind == "prm":
                self._roadmap = rm.build_prm(
                    self._free,
                    n_samples=p.n_samples,
                    k=p.k_neighbors,
                    rng=np.random.default_rng(self._seed),
                )
            else:
                self._roadmap = rm.build_cells(self._free)
            self._map_dirty = False
        free = self._free
        cands = [
            rm.observation_candidates(
                free,
                self.targets_[t],
                active_radius_m=self._task.active.radius_m,
                radius_fracs=p.observe_radius_fracs,
                n_angles=p.observe_angles,
            )
            for t in todo
        ]
        points = np.concatenate([np.array([[x, y]]), *[c.reshape(-1, 2) for c in cands]])
        graph, ids = self._roadmap.connect(points)
        if not free.contains(points[:1])[0]:  # pressed against a wall: join from the nearest free point
            graph, ids = self._join_outside(graph, ids, points[0])
        dist, pred = rm.shortest_paths(graph, ids[:1])
        start_node = int(ids[0])
        owner = np.repeat(np.arange(len(todo)), [len(c) for c in cands])
        cand_nodes = ids[1:]
        chosen = np.full(len(todo), -1)
        for i in range(len(todo)):
            nodes = cand_nodes[owner == i]
            if len(nodes):
                best = nodes[int(np.argmin(dist[0, nodes]))]
                if math.isfinite(dist[0, best]):
                    chosen[i] = best
        start_to = np.array([dist[0, c] if c >= 0 else np.inf for c in chosen])
        between = np.full((len(todo), len(todo)), np.inf)
        reach = np.flatnonzero(chosen >= 0)
        if len(reach):
            d2, _ = rm.shortest_paths(graph, chosen[reach])
            between[np.ix_(reach, reach)] = d2[:, chosen[reach]]
        np.fill_diagonal(between, 0.0)
        values = information_value_matrix(self._task.model, [obs.revealed.get(t, ()) for t in todo])
        instance = BudgetInstance(
            start_to_target_m=start_to,
            target_to_target_m=between,
            value_bits=values,
            budget=obs.budget_left,
            w_B=p.w_B,
            w_D=p.w_D,
            w_J=p.w_J,
            target_ids=tuple(todo),
        )
        plan = solve_budget(
            instance,
            time_limit_s=p.replan_time_limit_s,
            workers=p.replan_workers,
            hint=self._last_plan,  # mapped by target id
            deterministic=True,  # a deterministic-time cap: the same plan on any machine load
        )
        self._last_plan = plan
        self.plan_status_.append((obs.k, plan.status, plan.gap))
        self.plan_ = [
            PlanStep(todo[i], int(plan.reads[i]), tuple(graph.nodes_m[chosen[i]].tolist()))
            for i in plan.order
        ]
        self._graph, self._pred_start, self._start_node = graph, pred[0], start_node
        self._chosen = {todo[i]: int(chosen[i]) for i in range(len(todo))}
        self._start_leg(obs, first_leg=True)

    def _join_outside(
        self, graph: rm.Roadmap, ids: np.ndarray, xy: np.ndarray
    ) -> tuple[rm.Roadmap, np.ndarray]:
        """The agent's point is outside the free space (touching a wall): join it to the nearest free
        point, reached by a short segment that `connect` could not check."""
        from shapely.geometry import Point
        from shapely.ops import nearest_points

        near = nearest_points(self._free.region, Point(float(xy[0]), float(xy[1])))[0]
        inner = np.array([[near.x, near.y]])
        graph2, (node,) = graph.connect(inner)
        edge = np.array([[ids[0], node]], dtype=np.int64)
        graph3 = dataclasses.replace(
            graph2,
            edges=np.concatenate((graph2.edges, edge)),
            lengths_m=np.concatenate((graph2.lengths_m, [float(np.hypot(*(inner[0] - xy)))])),
        )
        return graph3, ids

    def _start_leg(self, obs: Observation, *, first_leg: bool = False) -> None:
        """The path to the current plan step's pose, shortcut where straight segments are free."""
        self._path = []
        self._path_i = 0
        if not self.plan_:
            return
        step = self.plan_[0]
        if step.target_id != self._leg_target:  # progress is judged per target, across re-plans
            self._leg_target = step.target_id
            self._progress.restart(obs.pose[0], obs.pose[1], obs.k)
        if first_leg:
            nodes = rm.path_nodes(self._pred_start, self._chosen[step.target_id])
            pts = self._graph.nodes_m[nodes]
        else:  # from where the agent stands: a fresh Dijkstra on the current graph
            graph, ids = self._roadmap.connect(np.array([obs.pose[:2], step.pose_m]))
            _, pred = rm.shortest_paths(graph, ids[:1])
            nodes = rm.path_nodes(pred[0], int(ids[1]))
            if len(nodes) < 2:
                self._replan = True  # not reachable from here: choose again
                self._last_replan_k = -(10**9)
                return
            pts = graph.nodes_m[nodes]
        self._path = self._shortcut(np.vstack((np.array([obs.pose[:2]]), pts)))

    def _shortcut(self, pts: np.ndarray) -> list[tuple[float, float]]:
        out = [0]
        i = 0
        while i < len(pts) - 1:
            later = np.arange(i + 1, len(pts))
            ok = self._free.segments_free(np.repeat(pts[i : i + 1], len(later), axis=0), pts[later])
            ok[0] = True  # the next roadmap node is always kept reachable
            i = int(later[np.flatnonzero(ok)[-1]])
            out.append(i)
        return [tuple(pts[j].tolist()) for j in out[1:]]

    # motion ---------------------------------------------------------------------------------------
    def _stuck(self, x: float, y: float, k: int) -> None:
        """No progress toward the current pose (`stuck_m` in `stuck_steps`): a failure there; plan again."""
        if not self._progress.stalled(x, y, k):
            return
        at_pose = bool(self._path) and math.dist(self._path[-1], (x, y)) <= self._p.waypoint_reached_m
        if self.plan_ and self._path and not at_pose:
            tid = self.plan_[0].target_id
            self._failures[tid] = self._failures.get(tid, 0) + 1
            self._replan = True
            self._last_replan_k = -(10**9)

    def _go(self, obs: Observation, step: PlanStep) -> Action:
        p = self._p
        x, y, _ = obs.pose
        path = self._path
        self._path_i = next_waypoint(path, self._path_i, x, y, p.lookahead_m)
        if path and math.dist(path[-1], (x, y)) > p.waypoint_reached_m:
            error = heading_error(obs.pose, *path[self._path_i])
            if self._backoff.step():
                return Action(self._backoff.velocity_mps, 0.0, mode="plan-go")
            if self._drive.blocked(error, self._front_gap_m):
                # The way is shut (a wall the map did not have, or a corner cut too close): back off
                # (the way the agent came is free), then plan on the map as it is now.
                self._replan = True
                return Action(self._backoff.start(), 0.0, mode="plan-go")
            return Action(*self._drive.steer(error, self._front_gap_m), mode="plan-go")
        # At the pose: face the target. Facing it and still not in S_I counts as a failure here.
        error = heading_error(obs.pose, *self.targets_[step.target_id])
        if abs(error) > p.face_tolerance_rad:
            return Action(0.0, self._drive.turn(error), mode="plan-go")
        self._failures[step.target_id] = self._failures.get(step.target_id, 0) + 1
        self._replan = True
        self._last_replan_k = -(10**9)
        self.plan_.pop(0)
        self._path = []
        return Action(0.0, 0.0, mode="plan-go")

    def _idle(self, obs: Observation) -> Action:
        if not self.explore:
            x, y, theta = obs.pose
            last_k, last_theta = self._scan_last
            if math.dist(self._scan_at, (x, y)) > self._task.agent.radius_m:  # somewhere new: a new scan
                self._scan_at, self._scanned_rad = (x, y), 0.0
            elif obs.k == last_k + 1:  # (steps spent on a plan in between turn it toward a target)
                self._scanned_rad += abs((theta - last_theta + math.pi) % (2 * math.pi) - math.pi)
            self._scan_last = (obs.k, theta)
            if self._scanned_rad >= 2 * math.pi:
                return Action(0.0, 0.0, mode="plan-wait")
            return Action(0.0, self._w_max, mode="plan-scan")
        p = self._p
        x, y, _ = obs.pose
        k = obs.k
        if k != self._explore_last_k + 1:  # back to exploring: progress is measured from here
            self._explore_progress.restart(x, y, k)
        self._explore_last_k = k
        if self._backoff.step():
            return Action(self._backoff.velocity_mps, 0.0, mode="plan-explore")
        due = k - self._explore_k >= p.explore_replan_steps
        if self._no_frontier and not due:
            return self._no_frontier_action(obs)
        if self._path and self._explore_progress.stalled(x, y, k):
            gx, gy = self._path[-1]
            self.grid_.ban(gx, gy, p.explore_ban_radius_m)
            due = True
        if due or not self._path or math.dist(self._path[-1], (x, y)) <= p.waypoint_reached_m:
            self._explore_k = k
            found = self.grid_.nearest_frontier(
                x, y, min_goal_m=min(1.0, self._task.passive.radius_m), margin_cost=8.0, lethal_cost=500.0
            )
            self._path = [] if found is None else [tuple(q) for q in found[1][1:].tolist()]
            self._path_i = 0
            self._no_frontier = found is None
            if found is not None:
                self._forgiven = False
                self._wander.restart()
        if not self._path:
            return self._no_frontier_action(obs)
        self._path_i = next_waypoint(self._path, self._path_i, x, y, p.lookahead_m)
        error = heading_error(obs.pose, *self._path[self._path_i])
        if self._drive.blocked(error, self._front_gap_m):
            self._explore_k = -(10**9)  # blocked: back off, then look for a frontier again
            return Action(self._backoff.start(), 0.0, mode="plan-explore")
        return Action(*self._drive.steer(error, self._front_gap_m), mode="plan-explore")

    def _no_frontier_action(self, obs: Observation) -> Action:
        """No frontier left (priorities 6 and 7 of the module docstring)."""
        left = [t for t in sorted(self.targets_) if t not in obs.classified]
        if left:
            given_up = [t for t in left if self._failures.get(t, 0) >= self._p.give_up_after]
            if given_up and not self._forgiven:
                self._forgiven = True
                for t in given_up:
                    del self._failures[t]
                self._replan = True
                self._last_replan_k = -(10**9)
                return Action(0.0, 0.0, mode="plan-explore")
            self.plan_ = [s for s in self.plan_ if s.target_id != left[0]]
            return Action(0.0, 0.0, self._classify(obs, left[0]), mode="plan-classify")
        error = self._wander.error(obs.pose[2], self._front_gap_m, obs.contact, obs.depth_m, self._angles)
        return Action(*self._drive.steer(error, self._front_gap_m), mode="plan-wander")

    def _classify(self, obs: Observation, target_id: str) -> Classify:
        p = self._interaction.posterior(obs.revealed.get(target_id, ()))
        return Classify(target_id, self._classes[int(np.argmax(p))])


def prm_planner(params: PlannerParams | None = None) -> RoadmapPlanner:
    return RoadmapPlanner(params, kind="prm")


def cells_planner(params: PlannerParams | None = None) -> RoadmapPlanner:
    return RoadmapPlanner(params, kind="cells")


def prm_explore_planner(params: PlannerParams | None = None) -> RoadmapPlanner:
    return RoadmapPlanner(params, kind="prm", explore=True)


def cells_explore_planner(params: PlannerParams | None = None) -> RoadmapPlanner:
    return RoadmapPlanner(params, kind="cells", explore=True)


@dataclass(frozen=True)
class GreedyReadAllParams(FrontierParams):
    """Frontier exploration's parameters with π_I reading every feature (stop only at certainty)."""

    stop_confidence: float = 1.0


class GreedyReadAll(FrontierExplore):
    """The paper's greedy read-everything agent: pursue the nearest visible target, read all its features
    (until the budget is spent), classify; explore by frontier when none is visible."""

    name = "greedy-read-all"

    def __init__(self, params: GreedyReadAllParams | None = None) -> None:
        super().__init__(params or GreedyReadAllParams())
