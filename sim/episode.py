"""One treasure-hunt episode: `Episode(scenario, condition, seed)`, `reset()`, `step(action)`.

| step of `step(action)` | what happens |
|---|---|
| 1. check | NaN, infinite or non-numeric motion, unknown feature or class names: `ValueError` |
|          | naming the field |
| 2. test decision | judged on the state the agent observed (before moving): accepted, or refused |
|                  | with a code and a reason (`TestOutcome`); a refusal costs nothing |
| 3. motion | (v, ω) clipped to the body's limits; pymunk moves the disc, which stops at walls and |
|           | slides along them |
| 4. sense | targets in S_P / S_I with line of sight, depth rays, contact, odometry under fog |
| 5. end | `terminated` when every target is classified, `truncated` when t reaches the horizon T |

Test decisions: `Observe(target)` reads the target's next feature in the fixed order (a named `feature`
must be that next one) and costs 1 (J += 1); it needs the target in S_I with line of sight, J < R under
money pressure, and an unclassified target with a feature left. `Classify(target, label)` needs a
target that has been detected (been in view) and is not classified yet.

Same scenario + condition + seed + actions ⇒ identical results, bit for bit: the episode's randomness
comes from one `SeedSequence(seed)` split into independent streams (world, odometry, recognition, and
the start pose when the scenario has a `start_region`; `episode.start_pose` is the pose of this reset).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from sim.conditions import Condition, ResolvedCondition
from sim.dynamics import Dynamics, body_frame_increment
from sim.geometry import wrap_angle
from sim.interface import (
    EMPTY_MAPPING,
    Action,
    Classify,
    Observation,
    Observe,
    TaskInfo,
    TestOutcome,
    VisibleTarget,
)
from sim.sensors import CONTACT_MARGIN_M, EffectiveSensors, SensorSuite
from sim.world import Scenario


@dataclass(frozen=True, slots=True)
class TargetTruth:
    """The hidden state of one target (never part of an observation)."""

    id: str
    class_index: int
    feature_indices: tuple[int, ...]


@dataclass(frozen=True, slots=True)
class OutcomeTruth:
    """What the log keeps beside an outcome: the true feature value, whether a label was right."""

    true_value: str | None = None
    correct: bool | None = None
    info_bits: float = 0.0  # increase of B from this decision
    entropy_drop_bits: float | None = None  # H(Y) − H(Y | revealed) for the target, after an observe


@dataclass(frozen=True, slots=True, eq=False)
class StepResult:
    """The outcome of one step, with the true state for the log (the agent gets only `observation`)."""

    observation: Observation
    k: int  # index of the step taken: it started at t = k·dt
    t_s: float  # time after the step
    pose: tuple[float, float, float]  # true world pose after the step
    requested: Action  # as the agent gave it
    action: Action  # as applied: motion clipped
    clipped: bool
    outcome: TestOutcome | None
    truth: OutcomeTruth | None
    visible_ids: tuple[str, ...]  # as observed (after missed detections), nearest first
    active_ids: tuple[str, ...]
    spent: int  # J
    information_bits: float  # B
    contact: bool
    terminated: bool
    truncated: bool
    end_reason: str | None  # "all_classified" or "time_up"

    @property
    def done(self) -> bool:
        return self.terminated or self.truncated


class Episode:
    """A seeded episode of a scenario under a condition. Call `reset()` before the first `step()`."""

    def __init__(
        self,
        scenario: Scenario,
        condition: str | Condition = "none",
        seed: int = 0,
        *,
        known_map: bool = False,
    ) -> None:
        if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        self.scenario = scenario
        self.condition = Condition.parse(condition) if isinstance(condition, str) else condition
        self.seed = int(seed)
        self.known_map = known_map
        self.start_pose = scenario.start_pose  # reset() draws it when the scenario has a start_region
        self.resolved: ResolvedCondition = self.condition.resolve(scenario)
        self.sensors = EffectiveSensors.under(
            scenario.sensors.passive,
            scenario.sensors.active,
            scenario.sensors.depth_rays,
            self.resolved.fog_radius_m,
        )
        self.max_steps = max(1, math.ceil(self.resolved.horizon_s / scenario.dt_s - 1e-9))
        self._model = scenario.model
        self._compiled = scenario.model.compiled
        self._class_names = scenario.model.class_variable.values
        self._feature_names = tuple(f.name for f in scenario.model.features)
        self._ids = tuple(t.id for t in scenario.targets)
        self._index_of = {tid: i for i, tid in enumerate(self._ids)}
        self._obstacle_map = (
            (
                *(tuple(tuple(v) for v in o.vertices_m) for o in scenario.workspace.obstacles),
                tuple(tuple(v) for v in scenario.workspace.boundary_polygon().tolist()),
            )
            if known_map
            else None
        )
        self._sensor_suite = SensorSuite(
            scenario.workspace, scenario.target_positions(), self.sensors, scenario.agent.radius_m
        )
        self.task = TaskInfo(
            scenario_id=scenario.id,
            condition=self.condition.name,
            dt_s=scenario.dt_s,
            horizon_s=self.resolved.horizon_s,
            budget=self.resolved.budget,
            agent=scenario.agent,
            passive=self.sensors.passive,
            active=self.sensors.active,
            depth_angles_rad=tuple(self._sensor_suite.depth_offsets_rad.tolist()),
            model=scenario.model,
            pose_frame="odometry" if self.condition.fog else "world",
            known_map=known_map,
        )
        self._started = False

    # --------------------------------------------------------------------------------------------
    def reset(self) -> Observation:
        """Draw the hidden world from the seed, place the agent at the start, return the first observation."""
        # A fourth child stream for the start region: spawn(4)[:3] are the same three streams as before.
        world_ss, odometry_ss, recognition_ss, start_ss = np.random.SeedSequence(self.seed).spawn(4)
        self.truth = self._draw_targets(np.random.Generator(np.random.PCG64(world_ss)))
        self._odometry_rng = np.random.Generator(np.random.PCG64(odometry_ss))
        self._recognition_rng = np.random.Generator(np.random.PCG64(recognition_ss))
        sc = self.scenario
        self.start_pose = sc.start_pose
        if sc.start_region is not None:
            # Clear by the contact distance, not the radius alone: a start within CONTACT_MARGIN_M of a
            # wall began the episode in contact (a planner with nothing to plan then stayed so for 600 s).
            drawn = sc.start_region.draw(
                sc.workspace,
                sc.agent.radius_m + CONTACT_MARGIN_M,
                np.random.Generator(np.random.PCG64(start_ss)),
            )
            if drawn is None:
                raise ValueError(
                    f"{sc.source}: agent.start_region: seed {self.seed} found no admissible start in "
                    f"{sc.start_region.MAX_TRIES} tries (inside the region, clear of obstacles by the "
                    f"agent's radius {sc.agent.radius_m} m + {CONTACT_MARGIN_M} m)"
                )
            self.start_pose = drawn
        self._dynamics = Dynamics(sc.workspace, sc.agent, self.start_pose, sc.dt_s)
        self._pose = tuple(float(v) for v in self.start_pose)
        self._odometry = (0.0, 0.0, 0.0)
        self._k = 0
        self._spent = 0
        self._information_bits = 0.0
        n = sc.n_targets
        self._revealed: list[list[int]] = [[] for _ in range(n)]
        self._mask = [0] * n
        self._classified: dict[int, str] = {}
        self._detected = np.zeros(n, dtype=bool)
        self._revealed_view: Mapping[str, tuple[str, ...]] = EMPTY_MAPPING
        self._classified_view: Mapping[str, str] = EMPTY_MAPPING
        self._done = False
        self._started = True
        obs, _, _, _ = self._sense(last_outcome=None)
        return obs

    def _draw_targets(self, rng: np.random.Generator) -> tuple[TargetTruth, ...]:
        model = self._model
        classes, features = self._compiled.sample(self.scenario.n_targets, rng)
        joint = self._compiled.joint
        out = []
        for i, spec in enumerate(self.scenario.targets):
            values = [int(classes[i]), *(int(v) for v in features[i])]
            if spec.class_value is not None or spec.features:
                # Draw the target's unfixed variables from the joint conditioned on the fixed ones.
                index: list[object] = [slice(None)] * joint.ndim
                if spec.class_value is not None:
                    index[0] = model.class_variable.index(spec.class_value)
                for name, value in spec.features:
                    axis = 1 + self._feature_names.index(name)
                    index[axis] = model.features[axis - 1].index(value)
                sub = joint[tuple(index)]
                total = float(sub.sum())
                if total <= 0.0:
                    raise ValueError(
                        f"{self.scenario.source}: targets[{i}]: the fixed class/features of "
                        f"{spec.id!r} have probability zero under the model"
                    )
                cum = np.cumsum(sub.ravel() / total)
                flat = min(int(np.searchsorted(cum, rng.random(), side="right")), cum.size - 1)
                free_axes = [a for a in range(joint.ndim) if isinstance(index[a], slice)]
                picked = np.unravel_index(flat, sub.shape)
                for axis, v in zip(free_axes, picked, strict=True):
                    values[axis] = int(v)
                for axis in range(joint.ndim):
                    if not isinstance(index[axis], slice):
                        values[axis] = int(index[axis])  # type: ignore[arg-type]
            out.append(TargetTruth(spec.id, values[0], tuple(values[1:])))
        return tuple(out)

    # --------------------------------------------------------------------------------------------
    def step(self, action: Action) -> StepResult:
        if not self._started:
            raise RuntimeError("call reset() before step()")
        if self._done:
            raise RuntimeError("the episode is over; call reset() to start again")
        if not isinstance(action, Action):
            raise ValueError(f"action must be a sim.interface.Action, got {type(action).__name__}")
        speed = _finite(action.speed_mps, "action.speed_mps")
        turn = _finite(action.turn_rate_radps, "action.turn_rate_radps")
        if action.mode is not None and not isinstance(action.mode, str):
            raise ValueError(f"action.mode must be a string or None, got {action.mode!r}")
        body = self.scenario.agent
        v = min(max(speed, -body.max_speed_mps), body.max_speed_mps)
        w = min(max(turn, -body.max_turn_rate_radps), body.max_turn_rate_radps)
        clipped = v != speed or w != turn

        outcome, truth = (None, None) if action.test is None else self._decide(action.test)

        before = self._pose
        self._pose = self._dynamics.step(v, w)
        if self.condition.fog:
            self._odometry = self._integrate_odometry(before, self._pose)
        k = self._k
        self._k = k + 1
        obs, visible_ids, active_ids, contact = self._sense(last_outcome=outcome)

        terminated = len(self._classified) == self.scenario.n_targets
        truncated = not terminated and self._k >= self.max_steps
        self._done = terminated or truncated
        applied = action if not clipped else Action(v, w, action.test, action.mode)
        return StepResult(
            observation=obs,
            k=k,
            t_s=obs.t_s,
            pose=self._pose,
            requested=action,
            action=applied,
            clipped=clipped,
            outcome=outcome,
            truth=truth,
            visible_ids=visible_ids,
            active_ids=active_ids,
            spent=self._spent,
            information_bits=self._information_bits,
            contact=contact,
            terminated=terminated,
            truncated=truncated,
            end_reason="all_classified" if terminated else ("time_up" if truncated else None),
        )

    # --------------------------------------------------------------------------------------------
    def _decide(self, test: Observe | Classify) -> tuple[TestOutcome, OutcomeTruth | None]:
        if isinstance(test, Observe):
            return self._observe(test)
        if isinstance(test, Classify):
            return self._classify(test)
        raise ValueError(f"action.test must be Observe, Classify or None, got {type(test).__name__}")

    def _observe(self, test: Observe) -> tuple[TestOutcome, OutcomeTruth | None]:
        tid = test.target_id
        if test.feature is not None and test.feature not in self._feature_names:
            raise ValueError(
                f"action.test.feature: unknown feature {test.feature!r}; expected one of "
                f"{list(self._feature_names)}"
            )

        def refuse(code: str, reason: str) -> tuple[TestOutcome, None]:
            return TestOutcome("observe", str(tid), False, code, reason), None

        i = self._index_of.get(tid) if isinstance(tid, str) else None
        # Unknown ids and targets out of S_I get the same answer: a refusal must not reveal what exists.
        if i is None or not self._sensor_suite.target_in_active(i):
            return refuse(
                "not_in_active_view",
                f"target {tid!r} is not in the active field of view S_I with line of sight",
            )
        if i in self._classified:
            return refuse("already_classified", f"target {tid!r} is already classified")
        revealed = self._revealed[i]
        n_features = len(self._feature_names)
        if test.feature is not None:
            wanted = self._feature_names.index(test.feature)
            if wanted < len(revealed):
                return refuse("already_revealed", f"feature {test.feature!r} of {tid!r} is already revealed")
            if wanted > len(revealed):
                return refuse(
                    "out_of_order",
                    f"features are revealed in a fixed order: the next feature of "
                    f"{tid!r} is {self._feature_names[len(revealed)]!r}, not {test.feature!r}",
                )
        if len(revealed) == n_features:
            return refuse("all_revealed", f"all {n_features} features of {tid!r} are already revealed")
        budget = self.resolved.budget
        if budget is not None and self._spent >= budget:
            return refuse("budget_exhausted", f"the budget R = {budget} is spent (J = {self._spent})")

        feature = len(revealed)
        true_value = self.truth[i].feature_indices[feature]
        value = true_value
        rate = self.scenario.recognition.misread_rate
        if rate > 0.0 and self._recognition_rng.random() < rate:
            others = [v for v in range(self._compiled.cardinalities[feature]) if v != true_value]
            value = others[int(self._recognition_rng.integers(len(others)))]
        revealed.append(value)
        old_mask = self._mask[i]
        self._mask[i] = old_mask | (1 << feature)
        gain = self._compiled.mutual_information(self._mask[i]) - self._compiled.mutual_information(old_mask)
        self._information_bits += gain
        self._spent += 1
        codes = self._compiled.codes(revealed)
        drop = float(self._compiled.entropy_drop_bits[codes])
        values = self._model.features[feature].values
        self._revealed_view = MappingProxyType(
            {**self._revealed_view, tid: (*self._revealed_view.get(tid, ()), values[value])}
        )
        return (
            TestOutcome("observe", tid, True, feature=self._feature_names[feature], value=values[value]),
            OutcomeTruth(
                true_value=values[true_value],
                info_bits=gain,
                entropy_drop_bits=None if math.isnan(drop) else drop,
            ),
        )

    def _classify(self, test: Classify) -> tuple[TestOutcome, OutcomeTruth | None]:
        tid, label = test.target_id, test.label
        if label not in self._class_names:
            raise ValueError(
                f"action.test.label: unknown class {label!r}; expected one of {list(self._class_names)}"
            )
        i = self._index_of.get(tid) if isinstance(tid, str) else None
        if i is None or not self._detected[i]:
            return TestOutcome(
                "classify",
                str(tid),
                False,
                "not_detected",
                f"target {tid!r} has not been detected",
                label=label,
            ), None
        if i in self._classified:
            return TestOutcome(
                "classify",
                tid,
                False,
                "already_classified",
                f"target {tid!r} is already classified",
                label=label,
            ), None
        self._classified[i] = label
        self._classified_view = MappingProxyType({**self._classified_view, tid: label})
        correct = self._class_names.index(label) == self.truth[i].class_index
        return TestOutcome("classify", tid, True, label=label), OutcomeTruth(correct=correct)

    # --------------------------------------------------------------------------------------------
    def _integrate_odometry(
        self, before: tuple[float, float, float], after: tuple[float, float, float]
    ) -> tuple[float, float, float]:
        forward, lateral, dtheta = body_frame_increment(before, after)
        noise = self.scenario.sensors.odometry_noise
        if not noise.is_exact:
            travel = math.hypot(forward, lateral)
            rng = self._odometry_rng
            scale = 1.0 + noise.distance_sigma_frac * float(rng.standard_normal())
            forward, lateral = forward * scale, lateral * scale
            dtheta += (noise.heading_sigma_rad_per_m * travel + noise.turn_sigma_frac * abs(dtheta)) * float(
                rng.standard_normal()
            )
        ox, oy, oth = self._odometry
        c, s = math.cos(oth), math.sin(oth)
        theta = wrap_angle(oth + dtheta)
        return (ox + c * forward - s * lateral, oy + s * forward + c * lateral, theta)

    def _false_alarm(self, depth: np.ndarray) -> VisibleTarget:
        """A detection of nothing: uniform over S_P's angle, at a range short of the wall seen there."""
        rng = self._recognition_rng
        passive, active = self.sensors.passive, self.sensors.active
        bearing = float(rng.uniform(-0.5, 0.5)) * passive.angle_rad
        ray = int(np.argmin(np.abs(self._sensor_suite.depth_offsets_rad - bearing)))
        range_m = float(rng.uniform(0.2, 1.0)) * float(depth[ray])
        in_active = range_m <= active.radius_m and abs(bearing) <= 0.5 * active.angle_rad
        return VisibleTarget(f"?{self._k}.0", range_m, bearing, in_active)

    def _sense(
        self, last_outcome: TestOutcome | None
    ) -> tuple[Observation, tuple[str, ...], tuple[str, ...], bool]:
        x, y, theta = self._pose
        suite = self._sensor_suite
        suite.sense_targets(x, y, theta)
        seen = np.flatnonzero(suite.in_passive | suite.in_active)
        miss = self.scenario.recognition.miss_rate
        if miss > 0.0 and len(seen):
            seen = seen[self._recognition_rng.random(len(seen)) >= miss]
        self._detected[seen] = True  # detected = shown to the agent at least once
        visible = sorted(
            (
                VisibleTarget(
                    self._ids[j],
                    float(suite.range_m[j]),
                    float(suite.bearing_rad[j]),
                    bool(suite.in_active[j]),
                )
                for j in seen.tolist()
            ),
            key=lambda v: (v.range_m, v.id),
        )
        depth = suite.depth(x, y, theta)
        rate = self.scenario.recognition.false_alarm_rate
        if rate > 0.0 and self._recognition_rng.random() < rate:
            visible = sorted([*visible, self._false_alarm(depth)], key=lambda v: (v.range_m, v.id))
        contact = suite.contact(x, y)
        obs = Observation(
            k=self._k,
            t_s=self._k * self.scenario.dt_s,
            pose=self._odometry if self.condition.fog else self._pose,
            pose_frame=self.task.pose_frame,
            spent=self._spent,
            budget=self.resolved.budget,
            visible=tuple(visible),
            revealed=self._revealed_view,
            classified=self._classified_view,
            depth_m=depth,
            contact=contact,
            last_outcome=last_outcome,
            obstacle_map=self._obstacle_map,
        )
        return obs, tuple(v.id for v in visible), tuple(v.id for v in visible if v.in_active), contact


def _finite(value: object, field: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
        raise ValueError(f"{field} must be a number, got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ValueError(f"{field} must be finite, got {out!r}")
    return out
