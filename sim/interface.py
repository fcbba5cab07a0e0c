"""What crosses between the world and whoever decides: actions, observations, task information.

An `Observation` holds only what the agent may know: its own pose (odometry under fog),
time, J and R, the targets now in view with their body-frame range and bearing, which of them are in
S_I, the features it has revealed and the labels it has given, depth ranges across S_P, contact, and
the obstacle map only in known-map mode. Hidden classes, unrevealed features and out-of-view targets
never appear in it. Everything here is immutable.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from sim.model import MeasurementModel
from sim.world import AgentBody, SectorSpec

EMPTY_MAPPING: Mapping = MappingProxyType({})


@dataclass(frozen=True, slots=True)
class Observe:
    """Test decision: read the next feature of a target in S_I (the fixed order; `feature` may name it)."""

    target_id: str
    feature: str | None = None


@dataclass(frozen=True, slots=True)
class Classify:
    """Test decision: stop observing a detected target and state its class (a value name of Y)."""

    target_id: str
    label: str


TestDecision = Observe | Classify


@dataclass(frozen=True, slots=True)
class Action:
    """Motion (v, ω) — clipped to the body's limits — plus at most one test decision.

    `mode` is a free label a strategy may set (e.g. its active sub-policy); it is logged as is.
    """

    speed_mps: float = 0.0
    turn_rate_radps: float = 0.0
    test: TestDecision | None = None
    mode: str | None = None


@dataclass(frozen=True, slots=True)
class TestOutcome:
    """What the agent learns about its test decision: accepted, or refused with a code and a reason.

    Refusal codes: `not_in_active_view`, `budget_exhausted`, `already_revealed`, `all_revealed`,
    `out_of_order`, `already_classified`, `not_detected`. A refused decision costs nothing.
    """

    kind: str  # "observe" or "classify"
    target_id: str
    accepted: bool
    code: str | None = None
    reason: str | None = None
    feature: str | None = None  # the feature read (observe)
    value: str | None = None  # the value as read (may be a misread under recognition noise)
    label: str | None = None  # the class stated (classify)


@dataclass(frozen=True, slots=True)
class VisibleTarget:
    """A target in view now: range and bearing in the body frame (bearing CCW from the heading)."""

    id: str
    range_m: float
    bearing_rad: float
    in_active: bool  # inside S_I with line of sight

    @property
    def x_body_m(self) -> float:
        return self.range_m * math.cos(self.bearing_rad)

    @property
    def y_body_m(self) -> float:
        return self.range_m * math.sin(self.bearing_rad)


@dataclass(frozen=True, slots=True, eq=False)
class Observation:
    k: int  # step index: this observation is the state at t = k·dt
    t_s: float
    pose: tuple[float, float, float]  # x_m, y_m, θ_rad in `pose_frame`
    pose_frame: str  # "world", or "odometry" (under fog: relative to the start, possibly drifting)
    spent: int  # J: features observed so far
    budget: int | None  # R, or None when unlimited
    visible: tuple[VisibleTarget, ...]  # nearest first
    revealed: Mapping[str, tuple[str, ...]]  # target id → values revealed so far, in reveal order
    classified: Mapping[str, str]  # target id → label stated
    depth_m: np.ndarray  # read-only ranges across S_P (max range where nothing is hit)
    contact: bool
    last_outcome: TestOutcome | None = None
    obstacle_map: tuple[tuple[tuple[float, float], ...], ...] | None = None  # known-map mode only

    @property
    def budget_left(self) -> int | None:
        return None if self.budget is None else self.budget - self.spent

    def in_active(self) -> tuple[VisibleTarget, ...]:
        return tuple(v for v in self.visible if v.in_active)


@dataclass(frozen=True)
class TaskInfo:
    """What an agent knows before the episode: the rules, its body and sensors, the measurement model.

    The measurement model (the CPTs learned in the training phase) is known; the workspace, target
    positions and classes are not (except the obstacle map in known-map mode, via the observation).
    """

    scenario_id: str
    condition: str
    dt_s: float
    horizon_s: float
    budget: int | None
    agent: AgentBody
    passive: SectorSpec  # in effect (after fog)
    active: SectorSpec  # in effect (after fog)
    depth_angles_rad: tuple[float, ...]  # body frame
    model: MeasurementModel = field(repr=False)
    pose_frame: str = "world"
    known_map: bool = False
