"""The treasure-hunt world as frozen data: workspace, obstacles, targets, agent body, sensors, limits.

A `Scenario` is what a scenario file describes (see `sim.scenario` for loading and validation, and
docs/scenarios.md for the format); an optional `StartRegion` has each episode draw its start pose from
its seed instead of starting at the fixed `start_pose`. Hidden target classes and features are not part
of it unless the file fixes them: an episode draws them from the scenario's measurement model with its
seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sim.geometry import edges_of, point_segment_distance, points_in_polygon
from sim.model import MeasurementModel


@dataclass(frozen=True, slots=True)
class Obstacle:
    """An opaque, rigid simple polygon (walls, boxes); blocks motion and line of sight."""

    id: str
    vertices_m: tuple[tuple[float, float], ...]

    def array(self) -> np.ndarray:
        return np.array(self.vertices_m, dtype=float)


@dataclass(frozen=True, slots=True)
class Workspace:
    """The rectangle [0, width] × [0, height] and the obstacles in it; its boundary is a wall too."""

    width_m: float
    height_m: float
    obstacles: tuple[Obstacle, ...]

    def polygons(self) -> list[np.ndarray]:
        return [o.array() for o in self.obstacles]

    def boundary_polygon(self) -> np.ndarray:
        w, h = self.width_m, self.height_m
        return np.array([[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]])

    def edge_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Every obstacle edge and the four boundary edges, as (a, b) end-point arrays (E, 2)."""
        return edges_of([*self.polygons(), self.boundary_polygon()])


@dataclass(frozen=True, slots=True)
class TargetSpec:
    """A target's fixed position, and optionally a fixed class and fixed feature values (by name)."""

    id: str
    x_m: float
    y_m: float
    class_value: str | None = None
    features: tuple[tuple[str, str], ...] = ()  # (feature name, value name) pairs fixed by the file


@dataclass(frozen=True, slots=True)
class AgentBody:
    """A disc driven as a unicycle: |v| ≤ max_speed_mps, |ω| ≤ max_turn_rate_radps."""

    kind: str  # "robot" or "human"
    radius_m: float
    max_speed_mps: float
    max_turn_rate_radps: float
    eye_height_m: float


@dataclass(frozen=True, slots=True)
class SectorSpec:
    """Radius and full opening angle of a sector field of view, apex at the agent, on its heading."""

    radius_m: float
    angle_rad: float


@dataclass(frozen=True, slots=True)
class OdometryNoise:
    """Seeded drift of the odometry the agent gets under fog (zero: exact dead reckoning).

    Each step the measured travel is scaled by (1 + N(0, distance_sigma_frac)) and the measured
    heading change gets N(0, heading_sigma_rad_per_m · |travel| + turn_sigma_frac · |Δθ|).
    """

    distance_sigma_frac: float = 0.0
    heading_sigma_rad_per_m: float = 0.0
    turn_sigma_frac: float = 0.0

    @property
    def is_exact(self) -> bool:
        return self.distance_sigma_frac == self.heading_sigma_rad_per_m == self.turn_sigma_frac == 0.0


@dataclass(frozen=True, slots=True)
class Sensors:
    """Passive S_P and active S_I sectors, the fog radius, the depth-sensor ray count, odometry noise."""

    passive: SectorSpec
    active: SectorSpec
    fog_radius_m: float
    depth_rays: int
    odometry_noise: OdometryNoise


@dataclass(frozen=True, slots=True)
class Recognition:
    """Per-step rates of recognition errors (the lab setting); all zero means perfect recognition.

    `miss_rate`: a target that is in view is left out of the observation; `false_alarm_rate`: the chance
    per step that a detection of nothing appears in S_P for that step (id `?k.j`, at a uniform bearing
    and a range short of the wall seen there; reading its features or classifying it is refused like any
    unknown id); `misread_rate`: an observed feature is reported as a different value (uniformly among
    the others).
    """

    miss_rate: float = 0.0
    false_alarm_rate: float = 0.0
    misread_rate: float = 0.0


@dataclass(frozen=True, slots=True)
class Limits:
    """The horizon T (always), T under the `time` condition, and the budget R under `money`."""

    horizon_s: float
    time_pressure_horizon_s: float
    budget: int


@dataclass(frozen=True, slots=True)
class StartRegion:
    """Where an episode's start pose is drawn from its seed: a simple polygon (a box is four vertices) and
    a heading range [theta_min_rad, theta_max_rad]. A drawn position is inside the polygon, outside every
    obstacle and at least the body's radius from every edge; `draw` gives up after MAX_TRIES candidates."""

    vertices_m: tuple[tuple[float, float], ...]
    theta_min_rad: float
    theta_max_rad: float

    MAX_TRIES = 10_000

    def clear_points(self, workspace: Workspace, radius_m: float, points_m: np.ndarray) -> np.ndarray:
        """Which of `points_m` (N, 2) are admissible start positions."""
        ok = points_in_polygon(points_m, np.array(self.vertices_m))
        for poly in workspace.polygons():
            ok &= ~points_in_polygon(points_m, poly)
        a, b = workspace.edge_arrays()
        return ok & (point_segment_distance(points_m, a, b).min(axis=1) >= radius_m)

    def draw(
        self, workspace: Workspace, radius_m: float, rng: np.random.Generator
    ) -> tuple[float, float, float] | None:
        """A start pose (x, y, θ) drawn from `rng`, or None if MAX_TRIES candidates were all refused."""
        v = np.array(self.vertices_m)
        lo, hi = v.min(axis=0), v.max(axis=0)
        for _ in range(self.MAX_TRIES // 100):
            pts = lo + (hi - lo) * rng.random((100, 2))
            ok = np.flatnonzero(self.clear_points(workspace, radius_m, pts))
            if len(ok):
                x, y = pts[ok[0]]
                theta = self.theta_min_rad + (self.theta_max_rad - self.theta_min_rad) * rng.random()
                return float(x), float(y), float(theta)
        return None


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario. `content_hash` is the sha256 of its canonical JSON form."""

    id: str
    description: str
    workspace: Workspace
    targets: tuple[TargetSpec, ...]
    agent: AgentBody
    start_pose: tuple[float, float, float]  # x_m, y_m, θ_rad
    sensors: Sensors
    model: MeasurementModel
    limits: Limits
    recognition: Recognition
    dt_s: float
    content_hash: str
    source: str  # where it was loaded from, for messages
    start_region: StartRegion | None = None  # None: every episode starts at start_pose

    @property
    def n_targets(self) -> int:
        return len(self.targets)

    def target_positions(self) -> np.ndarray:
        return np.array([[t.x_m, t.y_m] for t in self.targets], dtype=float).reshape(-1, 2)
