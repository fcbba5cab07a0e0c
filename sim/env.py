"""Gymnasium adapter: `TreasureHuntEnv`, registered as `TreasureHunt-v0` when this module is imported.

    import gymnasium, sim.env
    env = gymnasium.make("TreasureHunt-v0", scenario="webots-a", condition="fog")
    # or, without importing first: gymnasium.make("sim.env:TreasureHunt-v0", ...)

Target slots: slot i < r is the i-th target first sighted in this episode (its place in the file and its
id say nothing about where it is); a slot not yet given to a target stays empty, and a test on it is
refused. A slot carries data only while its target is in view. Slot r holds a detection that matches no
target (a false alarm, under recognition noise) while one is in view; it can never be read or classified.

| observation key | shape | meaning |
|---|---|---|
| pose | (3,) | x, y [m], θ [rad] (odometry frame under fog) |
| time_s | (1,) | time since the start |
| budget_left | (1,) | R − J, or -1 when the budget is unlimited |
| depth_m | (rays,) | depth ranges across S_P |
| contact | (1,) | 1 when touching a wall |
| targets | (r + 1, 5 + n) | per slot: visible, in S_I, range [m], bearing [rad], classified, then the |
|         |            | revealed value index of each feature (-1 = not revealed)                     |

| action key | space | meaning |
|---|---|---|
| motion | Box(2) | v [m/s], ω [rad/s], clipped to the body's limits |
| test | Discrete(1 + s·(1 + |Y|)), s = r + 1 | 0 none; 1 + i: observe the next feature of slot i; |
|      |                                      | 1 + s + i·|Y| + c: classify slot i as class c      |

Reward: ω_B·ΔB − ω_D·ΔD − ω_J·ΔJ + ω_C·(correct classification) − ω_C·(wrong one), weights from
`reward_weights` (default B only: bits gathered). Terminated when every target is classified,
truncated at the horizon T.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from sim.episode import Episode
from sim.interface import Action, Classify, Observation, Observe
from sim.scenario import load_scenario
from sim.world import Scenario


class TreasureHuntEnv(gymnasium.Env):
    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(
        self,
        scenario: str | Scenario = "webots-a",
        condition: str = "none",
        *,
        known_map: bool = False,
        reward_weights: dict[str, float] | None = None,
    ) -> None:
        super().__init__()
        self.scenario = load_scenario(scenario) if isinstance(scenario, str) else scenario
        self.condition = condition
        self.known_map = known_map
        weights = {"B": 1.0, "D": 0.0, "J": 0.0, "C": 0.0}
        unknown = set(reward_weights or {}) - set(weights)
        if unknown:
            raise ValueError(
                f"unknown reward weight(s) {sorted(unknown)}; expected some of {sorted(weights)}"
            )
        weights.update(reward_weights or {})
        self.reward_weights = weights
        probe = Episode(self.scenario, condition, 0, known_map=known_map)  # validates the condition
        task = probe.task
        self._ids = tuple(t.id for t in self.scenario.targets)
        self._slot: dict[str, int] = {}  # target id -> slot, in order of first sighting (reset() clears it)
        self._sighted: list[str] = []
        self._classes = self.scenario.model.class_variable.values
        self._features = self.scenario.model.features
        n = len(self._features)
        r = len(self._ids) + 1  # the last slot: a false alarm in view
        rays = len(task.depth_angles_rad)
        max_card = max(f.cardinality for f in self._features)
        reach = max(task.passive.radius_m, task.active.radius_m)
        low = np.concatenate([[0, 0, 0, -math.pi, 0], np.full(n, -1)])
        high = np.concatenate([[1, 1, reach, math.pi, 1], np.full(n, max_card - 1)])
        ws = self.scenario.workspace
        if task.pose_frame == "world":
            pose_low, pose_high = np.array([0.0, 0.0, -math.pi]), np.array([ws.width_m, ws.height_m, math.pi])
        else:  # odometry relative to the start; drift can carry it anywhere
            pose_low, pose_high = np.array([-np.inf, -np.inf, -math.pi]), np.array([np.inf, np.inf, math.pi])
        budget_high = float(task.budget) if task.budget is not None else 0.0
        self.observation_space = spaces.Dict(
            {
                "pose": spaces.Box(pose_low, pose_high, (3,), np.float64),
                "time_s": spaces.Box(0.0, task.horizon_s + task.dt_s, (1,), np.float64),
                "budget_left": spaces.Box(-1.0, budget_high, (1,), np.float64),
                "depth_m": spaces.Box(0.0, task.passive.radius_m, (rays,), np.float64),
                "contact": spaces.Box(0.0, 1.0, (1,), np.float64),
                "targets": spaces.Box(np.tile(low, (r, 1)), np.tile(high, (r, 1)), (r, 5 + n), np.float64),
            }
        )
        body = self.scenario.agent
        self.action_space = spaces.Dict(
            {
                "motion": spaces.Box(
                    np.array([-body.max_speed_mps, -body.max_turn_rate_radps]),
                    np.array([body.max_speed_mps, body.max_turn_rate_radps]),
                    (2,),
                    np.float64,
                ),
                "test": spaces.Discrete(1 + r * (1 + len(self._classes))),
            }
        )
        self._episode: Episode | None = None

    def _encode(self, obs: Observation) -> dict[str, np.ndarray]:
        r, n = len(self._ids), len(self._features)
        targets = np.zeros((r + 1, 5 + n))
        targets[:, 5:] = -1
        self._phantom = None
        for v in obs.visible:
            if v.id not in self._slot and not v.id.startswith("?"):
                self._slot[v.id] = len(self._sighted)
                self._sighted.append(v.id)
            i = self._slot.get(v.id, r)
            if i == r:
                if self._phantom is not None:
                    continue  # one false-alarm slot: keep the nearest
                self._phantom = v.id
            targets[i, 0:4] = (1.0, float(v.in_active), v.range_m, v.bearing_rad)
        for tid, values in obs.revealed.items():
            i = self._slot[tid]
            for j, value in enumerate(values):
                targets[i, 5 + j] = self._features[j].index(value)
        for tid in obs.classified:
            targets[self._slot[tid], 4] = 1.0
        left = obs.budget_left
        return {
            "pose": np.array(obs.pose, dtype=np.float64),
            "time_s": np.array([obs.t_s]),
            "budget_left": np.array([-1.0 if left is None else float(left)]),
            "depth_m": np.array(obs.depth_m, dtype=np.float64),
            "contact": np.array([1.0 if obs.contact else 0.0]),
            "targets": targets,
        }

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        super().reset(seed=seed)
        episode_seed = int(self.np_random.integers(0, 2**31 - 1))
        self._episode = Episode(self.scenario, self.condition, episode_seed, known_map=self.known_map)
        self._slot, self._sighted = {}, []
        obs = self._episode.reset()
        self._pose = self._episode.start_pose
        return self._encode(obs), {"episode_seed": episode_seed}

    def _decision(self, index: int) -> Observe | Classify | None:
        slots = len(self._ids) + 1
        if index == 0:
            return None
        if index <= slots:
            return Observe(self._slot_id(index - 1))
        slot, cls = divmod(index - 1 - slots, len(self._classes))
        return Classify(self._slot_id(slot), self._classes[cls])

    def _slot_id(self, slot: int) -> str:
        if slot < len(self._sighted):
            return self._sighted[slot]
        if slot < len(self._ids):
            return "?unsighted"  # a slot no target has been given yet
        return self._phantom or "?"  # the episode refuses it like any id that is not there

    def step(self, action: dict[str, Any]):
        if self._episode is None:
            raise RuntimeError("call reset() before step()")
        motion = np.asarray(action["motion"], dtype=float).reshape(2)
        test_index = int(action["test"])
        if not 0 <= test_index < self.action_space["test"].n:
            raise ValueError(
                f"action['test'] must be in [0, {self.action_space['test'].n}), got {test_index}"
            )
        result = self._episode.step(Action(float(motion[0]), float(motion[1]), self._decision(test_index)))
        w = self.reward_weights
        moved = math.hypot(result.pose[0] - self._pose[0], result.pose[1] - self._pose[1])
        self._pose = result.pose
        reward = w["B"] * (result.truth.info_bits if result.truth else 0.0) - w["D"] * moved
        if result.outcome is not None and result.outcome.accepted:
            if result.outcome.kind == "observe":
                reward -= w["J"]
            elif result.truth is not None:
                reward += w["C"] if result.truth.correct else -w["C"]
        info = {"outcome": result.outcome, "end_reason": result.end_reason}
        return self._encode(result.observation), float(reward), result.terminated, result.truncated, info


gymnasium.register(id="TreasureHunt-v0", entry_point="sim.env:TreasureHuntEnv")
