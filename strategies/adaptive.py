"""AdaptiveSwitch (the paper's Algorithm 1): greedy target policies, adaptive choice among π1, π2, π3.

    1  Π = [b1, b2, b3]ᵀ
    2  k = 0, g = 0
    3  while t_k ≤ t_T ∧ not all targets are classified          (printed "∨": see reading 1)
    4      if ∃ x_j ∈ S_I(q_k):            π_I                    (interact)
    7      else if o(t_k) ≠ ∅:             π_P;  k = 0, g = 0     (pursue)
    11     else if g > 0 ∧ k ≤ K:          π_g;  k = k + 1        (keep exploring with π_g)
    15     else if k ≥ K:                  Π[g] = γ·Π[g]           (it ran K steps without a target)
    18     else if not close to a wall:    Π[1] = 0
    20     else:                           Π[1] = β·(b1 + b2 + b3)
    23         Π = normalize(Π);  g ~ Π;   k = 0                  (k = 0 added: see reading 2)

Readings of the printed algorithm, each marked where it is made below:
1. The loop runs while time is left AND some target is unclassified; the printed "∨" would never stop.
   Here the episode owns that loop: it ends the run when either condition fails.
2. `k` is reset when a new heuristic is sampled; as printed it never is, so after the first K steps
   every sampling would discount at once.
3. Lines 15–23 sample a new heuristic but issue no action; here the new heuristic also takes its first
   step in the same control step, so the agent never idles for a step.
4. Lines 18–21 run only when k < K, i.e. right after pursuing or at the start (g = 0): that is when the
   "close to a wall" test re-enables or disables wall following, as printed. "Close to a wall" is
   contact, or a wall in view of the depth rays (nearer than `wall_near_m` if that is set).
5. `o(t_k)` is taken to mean the visible targets not yet classified: a classified target in view would
   otherwise pin the agent in π_P forever.
6. If Π is all zeros after line 18 (b2 = b3 = 0), normalize() has nothing to scale: the choice is then
   uniform over π2 and π3.

`recheck_wall_on_timeout` (default off, the printed algorithm) also runs the wall test of lines 18–21
after the discount of line 16, so that a heuristic timing out near a wall can hand over to π1: an
alternative reading for sensitivity runs, not the paper's.

`recheck_wall_on_timeout` (default off, the printed algorithm) also runs the wall test of lines 18–21
after the discount of line 16, so that a heuristic timing out near a wall can hand over to π1: an
alternative reading for sensitivity runs, not the paper's.

The sub-policy in use is the step's `mode`: interact, pursue, wall-follow, area-coverage, random-walk.

For fitting (`strategies.fit.fog`), `choice_due` (the test of line 11) and `next_probabilities` (lines
15–23 as a pure function of Π and the heuristic that ran) are the very code `act` runs, and each
heuristic exposes `action_probability` (`strategies.exploration`): with them a forward algorithm over the
latent heuristic g and Π gives the likelihood of a logged episode.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from sim.interface import Action, Observation, TaskInfo
from strategies.exploration import (
    AreaCoverage,
    AreaCoverageParams,
    Depth,
    RandomWalk,
    RandomWalkParams,
    WallFollow,
    WallFollowParams,
)
from strategies.params import params_to_dict
from strategies.targets import TargetPolicyFields


@dataclass(frozen=True)
class AdaptiveSwitchParams(TargetPolicyFields):
    """Defaults chosen before any run (the paper fits them to human data but does not print them)."""

    b: tuple[float, float, float] = (1 / 3, 1 / 3, 1 / 3)  # Π: initial probabilities of π1, π2, π3
    K: int = (
        200  # steps (20 s at dt = 0.1 s) a heuristic runs without seeing a target before Π[g] is discounted
    )
    gamma: float = 0.5  # discount of the heuristic that timed out
    beta: float = 1.0  # near a wall: Π[1] = β·(b1 + b2 + b3)
    wall_near_m: float = 0.0  # close to a wall: contact, or a depth hit nearer than this (0: any hit)
    recheck_wall_on_timeout: bool = False  # see the module docstring; False is Algorithm 1 as printed
    # the heuristics' own parameters
    wall_side: str = "right"
    wall_distance_m: float = 0.45
    lane_m: float = 1.2
    mean_leg_s: float = 6.0
    front_clear_m: float = 0.5
    speed_frac: float = 0.9

    def __post_init__(self) -> None:
        if len(self.b) != 3 or any(v < 0 for v in self.b) or sum(self.b) <= 0:
            raise ValueError(
                f"AdaptiveSwitchParams.b must be 3 non-negative numbers, not all 0, got {self.b!r}"
            )
        if self.K < 1:
            raise ValueError(f"AdaptiveSwitchParams.K must be >= 1, got {self.K!r}")
        if not 0 < self.gamma <= 1:
            raise ValueError(f"AdaptiveSwitchParams.gamma must be in (0, 1], got {self.gamma!r}")
        if self.beta < 0:
            raise ValueError(f"AdaptiveSwitchParams.beta must be >= 0, got {self.beta!r}")


def next_probabilities(
    p: AdaptiveSwitchParams, Pi: Sequence[float], g: int, timed_out: bool, near_wall: bool
) -> tuple[float, float, float]:
    """Lines 15–23: Π after heuristic `g` (0: none yet) ran out (`timed_out`) or a choice is due anyway,
    normalised (reading 6 when it is all zeros). In plain floats: the fit's forward algorithm calls it for
    every hypothesis of every segment, where three-element arrays cost more than the arithmetic."""
    Pi = [float(v) for v in Pi]
    if timed_out:
        Pi[g - 1] *= p.gamma  # line 16
    if not timed_out or p.recheck_wall_on_timeout:
        if not near_wall:  # line 18
            Pi[0] = 0.0  # line 19
        else:
            Pi[0] = p.beta * (Pi[0] + Pi[1] + Pi[2])  # line 21
    total = Pi[0] + Pi[1] + Pi[2]
    if total > 0:
        return (Pi[0] / total, Pi[1] / total, Pi[2] / total)
    return (0.0, 0.5, 0.5)  # line 23, reading 6


class AdaptiveSwitch:
    name = "adaptive-switch"

    def __init__(self, params: AdaptiveSwitchParams | None = None) -> None:
        self.p = params or AdaptiveSwitchParams()

    @property
    def params(self) -> dict[str, Any]:
        return params_to_dict(self.p)

    def reset(self, *, task: TaskInfo, seed: int, depth: Depth | None = None) -> None:
        """`depth`: the readings it and its heuristics share (a replay's `ReplayDepth`; default: its own)."""
        p = self.p
        self.rng = np.random.default_rng(seed)
        self.targets = p.greedy_targets(task)
        self._depth = depth or Depth(task)
        self.heuristics = (
            WallFollow(
                task,
                WallFollowParams(
                    side=p.wall_side,
                    wall_distance_m=p.wall_distance_m,
                    front_clear_m=p.front_clear_m,
                    speed_frac=p.speed_frac,
                ),
                depth=self._depth,
            ),
            AreaCoverage(
                task,
                AreaCoverageParams(lane_m=p.lane_m, front_clear_m=p.front_clear_m, speed_frac=p.speed_frac),
                depth=self._depth,
            ),
            RandomWalk(
                task,
                RandomWalkParams(
                    mean_leg_s=p.mean_leg_s, front_clear_m=p.front_clear_m, speed_frac=p.speed_frac
                ),
                rng=self.rng,
                depth=self._depth,
            ),
        )
        self.Pi = np.array(p.b, dtype=float)  # line 1
        self.k = 0  # line 2
        self.g = 0

    def choice_due(self, g: int, k: int) -> bool:
        """Line 11 fails: no heuristic yet (g = 0), or the current one ran more than K steps."""
        return not (g > 0 and k <= self.p.K)

    def close_to_wall(self, obs: Observation) -> bool:
        # Reading 4: close means a wall is detected (pattern 1: participants "follow the walls or obstacles
        # detected"), i.e. a depth ray returns a hit — within 1 m under fog — or the body touches one.
        near = self.p.wall_near_m if self.p.wall_near_m > 0 else self._depth.max_range_m - 1e-9
        return obs.contact or self._depth.nearest_m(obs) < near

    def act(self, obs: Observation) -> Action:
        p = self.p
        greedy = self.targets.action(obs)  # line 4: π_I; line 7: π_P (reading 5: unclassified targets)
        if greedy is not None:
            if greedy.mode == "pursue":
                self.k, self.g = 0, 0  # line 9
            return greedy
        if self.choice_due(self.g, self.k):  # lines 14–23: choose a heuristic
            timed_out = self.k >= p.K  # line 15
            self.Pi = np.array(next_probabilities(p, self.Pi, self.g, timed_out, self.close_to_wall(obs)))
            self.g = 1 + int(self.rng.choice(3, p=self.Pi))  # line 24
            self.k = 0  # reading 2: a new heuristic starts its own count
            self.heuristics[self.g - 1].restart(obs)
        heuristic = self.heuristics[self.g - 1]  # lines 11–13 (and reading 3 right after sampling)
        self.k += 1
        v, w = heuristic.motion(obs)
        return Action(v, w, mode=heuristic.mode)
