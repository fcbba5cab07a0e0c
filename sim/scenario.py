"""Scenario files: loading with validation, writing back, and the shipped scenarios.

A scenario is a JSON file (format `treasurehunt-scenario/1`, documented in docs/scenarios.md). Loading
validates everything and reports the file, the field and the bad value of the first problem, e.g.

    my-world.json: targets[3].position_m: target 't04' at (5.0, 5.0) lies inside obstacle 'box-2'

Omitted sections take the defaults below (`AGENT_DEFAULTS` for the agent's `kind`, `default_model_spec`:
what the paper leaves open); the content hash is taken over the completed form, so two files that mean
the same scenario hash alike. Whether every target can be observed is `sim.reachability`'s; generated
worlds are `sim.generate`'s.

One file for one format, over 600 lines: parsing (`parse_scenario`) and writing (`scenario_to_json_dict`)
are its two directions, and a field added to one must be added to the other in the same place.

This module and `sim.log` are the only places in `sim` that touch files.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from sim.geometry import point_segment_distance, points_in_polygon, segments_hit_edges
from sim.model import MeasurementModel
from sim.sensors import CONTACT_MARGIN_M
from sim.world import (
    AgentBody,
    Limits,
    Obstacle,
    OdometryNoise,
    Recognition,
    Scenario,
    SectorSpec,
    Sensors,
    StartRegion,
    TargetSpec,
    Workspace,
)

FORMAT = "treasurehunt-scenario/1"

#: Agent and sensor defaults by kind (where the paper gives no figure: docs/scenarios.md lists them).
AGENT_DEFAULTS: Mapping[str, Mapping[str, float]] = {
    "robot": {
        "radius_m": 0.2,
        "max_speed_mps": 0.5,
        "max_turn_rate_radps": 1.5,
        "eye_height_m": 0.3,
        "passive_radius_m": 5.0,
    },
    "human": {
        "radius_m": 0.25,
        "max_speed_mps": 1.2,
        "max_turn_rate_radps": 1.6,
        "eye_height_m": 1.6,
        "passive_radius_m": 8.0,
    },
}


def default_model_spec() -> dict[str, Any]:
    """Naive Bayes over three binary features revealed in the order shape, colour, texture."""
    return {
        "class": {"name": "class", "values": ["treasure", "not-treasure"]},
        "features": [
            {"name": "shape", "values": ["sphere", "cube"]},
            {"name": "colour", "values": ["red", "blue"]},
            {"name": "texture", "values": ["striped", "plain"]},
        ],
        "cpts": {
            "class": {"parents": [], "table": [[0.5], [0.5]]},
            "shape": {"parents": ["class"], "table": [[0.8, 0.3], [0.2, 0.7]]},
            "colour": {"parents": ["class"], "table": [[0.7, 0.25], [0.3, 0.75]]},
            "texture": {"parents": ["class"], "table": [[0.6, 0.4], [0.4, 0.6]]},
        },
    }


class ScenarioError(ValueError):
    """A scenario file is malformed: the message names the file, the field and the bad value."""


@dataclass(frozen=True)
class _Field:
    """Reads one mapping of a scenario file, naming the file and the field path in every error."""

    source: str
    path: str
    data: Mapping[str, Any]

    def fail(self, key: str | None, message: str) -> ScenarioError:
        where = f"{self.path}.{key}" if key and self.path else (key or self.path or "(top level)")
        return ScenarioError(f"{self.source}: {where}: {message}")

    def child(self, key: str, default: Mapping[str, Any] | None = None) -> _Field:
        value = self.data.get(key, default)
        if not isinstance(value, Mapping):
            raise self.fail(key, f"must be an object, got {value!r}")
        return _Field(self.source, f"{self.path}.{key}" if self.path else key, value)

    def only(self, *keys: str) -> None:
        unknown = sorted(set(self.data) - set(keys))
        if unknown:
            raise self.fail(None, f"unknown field(s) {unknown}; expected some of {sorted(keys)}")

    def number(
        self,
        key: str,
        default: float | None = None,
        *,
        minimum: float | None = None,
        positive: bool = False,
        maximum: float | None = None,
    ) -> float:
        value = self.data.get(key, default)
        if value is None:
            raise self.fail(key, "is required")
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise self.fail(key, f"must be a finite number, got {value!r}")
        if positive and value <= 0:
            raise self.fail(key, f"must be > 0, got {value!r}")
        if minimum is not None and value < minimum:
            raise self.fail(key, f"must be >= {minimum}, got {value!r}")
        if maximum is not None and value > maximum:
            raise self.fail(key, f"must be <= {maximum}, got {value!r}")
        return float(value)

    def integer(self, key: str, default: int | None = None, *, minimum: int = 0) -> int:
        value = self.data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be an integer, got {value!r}")
        if value < minimum:
            raise self.fail(key, f"must be >= {minimum}, got {value!r}")
        return value

    def text(self, key: str, default: str | None = None) -> str:
        value = self.data.get(key, default)
        if not isinstance(value, str) or not value:
            raise self.fail(key, f"must be a non-empty string, got {value!r}")
        return value

    def point(self, key: str) -> tuple[float, float]:
        value = self.data.get(key)
        if (
            not isinstance(value, list | tuple)
            or len(value) != 2
            or not all(
                isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in value
            )
        ):
            raise self.fail(key, f"must be [x, y] with finite numbers, got {value!r}")
        return float(value[0]), float(value[1])


# ------------------------------------------------------------------------------------------------
def parse_scenario(data: Any, source: str = "<scenario>") -> Scenario:
    """Validate a scenario in its JSON form and build it. Raises ScenarioError."""
    if not isinstance(data, Mapping):
        raise ScenarioError(f"{source}: (top level): must be a JSON object, got {type(data).__name__}")
    top = _Field(source, "", data)
    top.only(
        "format",
        "id",
        "description",
        "aliases",
        "dt_s",
        "workspace",
        "agent",
        "sensors",
        "limits",
        "recognition",
        "model",
        "targets",
    )
    if data.get("format", FORMAT) != FORMAT:
        raise top.fail("format", f"must be {FORMAT!r}, got {data.get('format')!r}")
    scenario_id = top.text("id")
    description = str(data.get("description", ""))
    aliases = data.get("aliases", [])
    if not isinstance(aliases, list) or not all(isinstance(a, str) and a for a in aliases):
        raise top.fail("aliases", f"must be a list of names, got {aliases!r}")
    dt_s = top.number("dt_s", 0.1, positive=True)

    ws = top.child("workspace")
    ws.only("width_m", "height_m", "obstacles")
    width_m = ws.number("width_m", positive=True)
    height_m = ws.number("height_m", positive=True)
    obstacles_raw = ws.data.get("obstacles", [])
    if not isinstance(obstacles_raw, list):
        raise ws.fail("obstacles", f"must be a list, got {obstacles_raw!r}")
    obstacles = []
    seen_ids: set[str] = set()
    for i, raw in enumerate(obstacles_raw):
        if not isinstance(raw, Mapping):
            raise ws.fail(f"obstacles[{i}]", f"must be an object, got {raw!r}")
        o = _Field(source, f"workspace.obstacles[{i}]", raw)
        o.only("id", "vertices_m")
        oid = o.text("id", f"obstacle-{i + 1}")
        if oid in seen_ids:
            raise o.fail("id", f"duplicate obstacle id {oid!r}")
        seen_ids.add(oid)
        verts = raw.get("vertices_m")
        if not isinstance(verts, list) or len(verts) < 3:
            raise o.fail("vertices_m", f"needs at least 3 [x, y] vertices, got {verts!r}")
        points = [
            _Field(source, f"{o.path}.vertices_m", {str(j): v for j, v in enumerate(verts)}).point(str(j))
            for j in range(len(verts))
        ]
        _check_polygon(o, oid, points, width_m, height_m)
        obstacles.append(Obstacle(oid, tuple(points)))
    workspace = Workspace(width_m, height_m, tuple(obstacles))

    ag = top.child("agent", {})
    ag.only(
        "kind",
        "radius_m",
        "max_speed_mps",
        "max_turn_rate_radps",
        "eye_height_m",
        "start_pose",
        "start_region",
    )
    kind = ag.text("kind", "robot")
    if kind not in AGENT_DEFAULTS:
        raise ag.fail("kind", f"must be one of {sorted(AGENT_DEFAULTS)}, got {kind!r}")
    d = AGENT_DEFAULTS[kind]
    agent = AgentBody(
        kind=kind,
        radius_m=ag.number("radius_m", d["radius_m"], positive=True),
        max_speed_mps=ag.number("max_speed_mps", d["max_speed_mps"], positive=True),
        max_turn_rate_radps=ag.number("max_turn_rate_radps", d["max_turn_rate_radps"], positive=True),
        eye_height_m=ag.number("eye_height_m", d["eye_height_m"], positive=True),
    )
    sp = ag.child("start_pose")
    sp.only("x_m", "y_m", "theta_deg")
    start_pose = (sp.number("x_m"), sp.number("y_m"), math.radians(sp.number("theta_deg", 0.0)))

    se = top.child("sensors", {})
    se.only("passive", "active", "fog_radius_m", "depth_rays", "odometry_noise")
    sensors = Sensors(
        passive=_sector(se.child("passive", {}), d["passive_radius_m"], 90.0),
        active=_sector(se.child("active", {}), 1.5, 60.0),
        fog_radius_m=se.number("fog_radius_m", 1.0, positive=True),
        depth_rays=se.integer("depth_rays", 100, minimum=1),
        odometry_noise=_odometry(se.child("odometry_noise", {})),
    )
    # S_I must lie inside S_P (the episode counts a target visible if it is in either). Both sectors share
    # the apex and heading and fog cuts both to the same radius, so this holds under fog as well.
    p_s, a_s = sensors.passive, sensors.active
    if a_s.radius_m > p_s.radius_m or a_s.angle_rad > p_s.angle_rad:
        raise se.fail(
            "active",
            f"S_I (radius_m {a_s.radius_m:g}, angle_deg {math.degrees(a_s.angle_rad):g}) must lie inside "
            f"S_P = sensors.passive (radius_m {p_s.radius_m:g}, angle_deg {math.degrees(p_s.angle_rad):g}): "
            "sensors.active.radius_m <= sensors.passive.radius_m and "
            "sensors.active.angle_deg <= sensors.passive.angle_deg",
        )

    li = top.child("limits", {})
    li.only("horizon_s", "time_pressure_horizon_s", "budget")
    horizon_s = li.number("horizon_s", 600.0, positive=True)
    limits = Limits(
        horizon_s=horizon_s,
        time_pressure_horizon_s=li.number("time_pressure_horizon_s", horizon_s / 2, positive=True),
        budget=li.integer("budget", len(data.get("targets", []) or [])),
    )
    if limits.time_pressure_horizon_s > limits.horizon_s:
        raise li.fail(
            "time_pressure_horizon_s",
            f"must not exceed horizon_s ({limits.horizon_s}), got {limits.time_pressure_horizon_s}",
        )

    rc = top.child("recognition", {})
    rc.only("miss_rate", "false_alarm_rate", "misread_rate")
    recognition = Recognition(
        miss_rate=rc.number("miss_rate", 0.0, minimum=0.0, maximum=1.0),
        false_alarm_rate=rc.number("false_alarm_rate", 0.0, minimum=0.0, maximum=1.0),
        misread_rate=rc.number("misread_rate", 0.0, minimum=0.0, maximum=1.0),
    )

    model_raw = data.get("model", default_model_spec())
    try:
        model = MeasurementModel.from_spec(model_raw)
    except (KeyError, TypeError) as exc:
        raise top.fail("model", f"is malformed (missing or wrong {exc})") from None
    except ValueError as exc:
        raise top.fail("model", str(exc)) from None

    targets = _targets(top, workspace, model)

    edges_a, edges_b = workspace.edge_arrays()
    sx, sy, _ = start_pose
    if not (0 < sx < width_m and 0 < sy < height_m):
        raise sp.fail(None, f"start ({sx}, {sy}) is outside the workspace [0, {width_m}] × [0, {height_m}]")
    for o in obstacles:
        if points_in_polygon([[sx, sy]], o.array())[0]:
            raise sp.fail(None, f"start ({sx}, {sy}) lies inside obstacle {o.id!r}")
    clearance = float(point_segment_distance(np.array([[sx, sy]]), edges_a, edges_b).min())
    if clearance < agent.radius_m:
        raise sp.fail(
            None,
            f"start ({sx}, {sy}) is {clearance:.3f} m from a wall, less than the agent's "
            f"radius {agent.radius_m} m",
        )
    start_region = _start_region(ag, workspace, agent) if "start_region" in ag.data else None

    normal = scenario_to_json_dict(
        scenario_id,
        description,
        aliases,
        dt_s,
        workspace,
        agent,
        start_pose,
        sensors,
        limits,
        recognition,
        model,
        targets,
        start_region,
    )
    return Scenario(
        id=scenario_id,
        description=description,
        workspace=workspace,
        targets=targets,
        agent=agent,
        start_pose=start_pose,
        sensors=sensors,
        model=model,
        limits=limits,
        recognition=recognition,
        dt_s=dt_s,
        content_hash=content_hash(normal),
        source=source,
        start_region=start_region,
    )


def _start_region(ag: _Field, workspace: Workspace, agent: AgentBody) -> StartRegion:
    rg = ag.child("start_region")
    rg.only("box_m", "polygon_m", "theta_deg")
    if ("box_m" in rg.data) == ("polygon_m" in rg.data):
        raise rg.fail(
            None,
            "needs exactly one of box_m [x_min, y_min, x_max, y_max] or polygon_m [[x, y], ...], "
            f"got {sorted(k for k in rg.data if k != 'theta_deg')}",
        )
    if "box_m" in rg.data:
        raw = rg.data["box_m"]
        if not (
            isinstance(raw, list)
            and len(raw) == 4
            and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in raw)
            and raw[0] < raw[2]
            and raw[1] < raw[3]
        ):
            raise rg.fail(
                "box_m",
                f"must be [x_min, y_min, x_max, y_max] with x_min < x_max, y_min < y_max, got {raw!r}",
            )
        x0, y0, x1, y1 = (float(v) for v in raw)
        points = [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]
        key = "box_m"
    else:
        raw = rg.data["polygon_m"]
        if not isinstance(raw, list) or len(raw) < 3:
            raise rg.fail("polygon_m", f"needs at least 3 [x, y] vertices, got {raw!r}")
        points = [
            _Field(rg.source, f"{rg.path}.polygon_m", {str(j): v for j, v in enumerate(raw)}).point(str(j))
            for j in range(len(raw))
        ]
        key = "polygon_m"
    _check_polygon(rg, "start_region", points, workspace.width_m, workspace.height_m, key=key, what="region")
    theta = rg.data.get("theta_deg", [-180.0, 180.0])
    if not (
        isinstance(theta, list)
        and len(theta) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in theta)
        and theta[0] <= theta[1] <= theta[0] + 360
    ):
        raise rg.fail(
            "theta_deg", f"must be [min, max] in degrees with min <= max <= min + 360, got {theta!r}"
        )
    region = StartRegion(tuple(points), math.radians(theta[0]), math.radians(theta[1]))
    # The episode draws with up to MAX_TRIES candidates; a region that gives nothing to a fixed probe of
    # as many is refused here rather than in the middle of a run.
    if region.draw(workspace, agent.radius_m + CONTACT_MARGIN_M, np.random.default_rng(0)) is None:
        raise rg.fail(
            key,
            f"no admissible start in {StartRegion.MAX_TRIES} random tries: the region needs points inside "
            f"the workspace, outside every obstacle and at least the agent's radius {agent.radius_m} m "
            f"+ {CONTACT_MARGIN_M} m (out of contact) from every wall",
        )
    return region


def _sector(f: _Field, radius_m: float, angle_deg: float) -> SectorSpec:
    f.only("radius_m", "angle_deg")
    return SectorSpec(
        radius_m=f.number("radius_m", radius_m, positive=True),
        angle_rad=math.radians(f.number("angle_deg", angle_deg, positive=True, maximum=360.0)),
    )


def _odometry(f: _Field) -> OdometryNoise:
    f.only("distance_sigma_frac", "heading_sigma_rad_per_m", "turn_sigma_frac")
    return OdometryNoise(
        distance_sigma_frac=f.number("distance_sigma_frac", 0.0, minimum=0.0),
        heading_sigma_rad_per_m=f.number("heading_sigma_rad_per_m", 0.0, minimum=0.0),
        turn_sigma_frac=f.number("turn_sigma_frac", 0.0, minimum=0.0),
    )


def _check_polygon(
    o: _Field,
    oid: str,
    points: list[tuple[float, float]],
    width_m: float,
    height_m: float,
    *,
    key: str = "vertices_m",
    what: str = "obstacle",
) -> None:
    for x, y in points:
        if not (0 <= x <= width_m and 0 <= y <= height_m):
            raise o.fail(
                key,
                f"vertex ({x}, {y}) of {oid!r} is outside the workspace [0, {width_m}] × [0, {height_m}]",
            )
    arr = np.array(points)
    # Simple polygon: no two non-adjacent edges meet.
    a, b = arr, np.roll(arr, -1, axis=0)
    hits = segments_hit_edges(a, b, a, b)
    n = len(arr)
    for i in range(n):
        for j in range(i + 2, n):
            if (i, j) != (0, n - 1) and hits[i, j]:
                raise o.fail(key, f"{what} {oid!r} is self-intersecting (edges {i} and {j} cross)")
    area2 = float(np.sum(arr[:, 0] * np.roll(arr[:, 1], -1) - np.roll(arr[:, 0], -1) * arr[:, 1]))
    if abs(area2) < 1e-12:
        raise o.fail(key, f"{what} {oid!r} has zero area")


def _targets(top: _Field, workspace: Workspace, model: MeasurementModel) -> tuple[TargetSpec, ...]:
    raw_list = top.data.get("targets")
    if not isinstance(raw_list, list) or not raw_list:
        raise top.fail("targets", f"must be a non-empty list, got {raw_list!r}")
    targets: list[TargetSpec] = []
    placed: list[tuple[str, float, float]] = []  # (id, x, y) of every target whose position is valid
    first_error: ScenarioError | None = None
    try:
        _target_fields(top, raw_list, workspace, model, placed, targets)
    except ScenarioError as exc:
        first_error = exc
    # Inside an obstacle: one vectorised test per obstacle, and the lowest index reported first, before
    # any later problem, as if each target had been checked in turn (a file of 10⁶ targets loads in
    # seconds, not hours).
    first_index = len(placed) if first_error is not None else len(raw_list)
    if placed:
        xy = np.array([[x, y] for _, x, y in placed])
        for o in workspace.obstacles:
            poly = o.array()
            lo, hi = poly.min(axis=0), poly.max(axis=0)
            box = np.flatnonzero(np.all((xy >= lo) & (xy <= hi), axis=1))
            hit = box[points_in_polygon(xy[box], poly)] if len(box) else box
            if len(hit) and int(hit[0]) < first_index:
                first_index = int(hit[0])
                tid, x, y = placed[first_index]
                first_error = _Field(top.source, f"targets[{first_index}]", {}).fail(
                    "position_m", f"target {tid!r} at ({x}, {y}) lies inside obstacle {o.id!r}"
                )
    if first_error is not None:
        raise first_error
    return tuple(targets)


def _target_fields(
    top: _Field,
    raw_list: list[Any],
    workspace: Workspace,
    model: MeasurementModel,
    placed: list[tuple[str, float, float]],
    targets: list[TargetSpec],
) -> None:
    """Everything about each target but the obstacles, in file order; appends to `placed` once a
    target's position is read and to `targets` once the whole target is."""
    feature_by_name = {f.name: f for f in model.features}
    seen: set[str] = set()
    for i, raw in enumerate(raw_list):
        if not isinstance(raw, Mapping):
            raise top.fail(f"targets[{i}]", f"must be an object, got {raw!r}")
        t = _Field(top.source, f"targets[{i}]", raw)
        t.only("id", "position_m", "class", "features")
        tid = t.text("id")
        if tid.startswith("?"):
            raise t.fail("id", f"target ids may not start with '?' (false alarms use it), got {tid!r}")
        if tid in seen:
            raise t.fail("id", f"duplicate target id {tid!r}")
        seen.add(tid)
        x, y = t.point("position_m")
        if not (0 < x < workspace.width_m and 0 < y < workspace.height_m):
            raise t.fail(
                "position_m",
                f"target {tid!r} at ({x}, {y}) is outside the workspace "
                f"[0, {workspace.width_m}] × [0, {workspace.height_m}]",
            )
        placed.append((tid, x, y))
        class_value = raw.get("class")
        if class_value is not None and class_value not in model.class_variable.values:
            raise t.fail(
                "class",
                f"unknown class {class_value!r} for target {tid!r}; expected one of "
                f"{list(model.class_variable.values)}",
            )
        feats_raw = raw.get("features", {})
        if not isinstance(feats_raw, Mapping):
            raise t.fail("features", f"must be an object of feature name to value, got {feats_raw!r}")
        fixed = []
        for name, value in feats_raw.items():
            if name not in feature_by_name:
                raise t.fail(
                    "features",
                    f"unknown feature {name!r} for target {tid!r}; expected some of {list(feature_by_name)}",
                )
            if value not in feature_by_name[name].values:
                raise t.fail(
                    f"features.{name}",
                    f"unknown value {value!r} for target {tid!r}; expected one "
                    f"of {list(feature_by_name[name].values)}",
                )
            fixed.append((name, value))
        targets.append(TargetSpec(tid, x, y, class_value, tuple(fixed)))


# ------------------------------------------------------------------------------------------------
def scenario_to_json_dict(
    scenario_id: str,
    description: str,
    aliases: list[str],
    dt_s: float,
    workspace: Workspace,
    agent: AgentBody,
    start_pose: tuple[float, float, float],
    sensors: Sensors,
    limits: Limits,
    recognition: Recognition,
    model: MeasurementModel,
    targets: tuple[TargetSpec, ...],
    start_region: StartRegion | None = None,
) -> dict[str, Any]:
    """The completed JSON form (every default written out; `start_region` only when there is one, so
    files without it keep their hash)."""

    def target(t: TargetSpec) -> dict[str, Any]:
        out: dict[str, Any] = {"id": t.id, "position_m": [t.x_m, t.y_m]}
        if t.class_value is not None:
            out["class"] = t.class_value
        if t.features:
            out["features"] = dict(t.features)
        return out

    return {
        "format": FORMAT,
        "id": scenario_id,
        "description": description,
        "aliases": list(aliases),
        "dt_s": dt_s,
        "workspace": {
            "width_m": workspace.width_m,
            "height_m": workspace.height_m,
            "obstacles": [
                {"id": o.id, "vertices_m": [list(v) for v in o.vertices_m]} for o in workspace.obstacles
            ],
        },
        "agent": {
            "kind": agent.kind,
            "radius_m": agent.radius_m,
            "max_speed_mps": agent.max_speed_mps,
            "max_turn_rate_radps": agent.max_turn_rate_radps,
            "eye_height_m": agent.eye_height_m,
            "start_pose": {
                "x_m": start_pose[0],
                "y_m": start_pose[1],
                "theta_deg": round(math.degrees(start_pose[2]), 9),
            },
            **(
                {
                    "start_region": {
                        "polygon_m": [list(v) for v in start_region.vertices_m],
                        "theta_deg": [
                            round(math.degrees(start_region.theta_min_rad), 9),
                            round(math.degrees(start_region.theta_max_rad), 9),
                        ],
                    }
                }
                if start_region is not None
                else {}
            ),
        },
        "sensors": {
            "passive": {
                "radius_m": sensors.passive.radius_m,
                "angle_deg": round(math.degrees(sensors.passive.angle_rad), 9),
            },
            "active": {
                "radius_m": sensors.active.radius_m,
                "angle_deg": round(math.degrees(sensors.active.angle_rad), 9),
            },
            "fog_radius_m": sensors.fog_radius_m,
            "depth_rays": sensors.depth_rays,
            "odometry_noise": {
                "distance_sigma_frac": sensors.odometry_noise.distance_sigma_frac,
                "heading_sigma_rad_per_m": sensors.odometry_noise.heading_sigma_rad_per_m,
                "turn_sigma_frac": sensors.odometry_noise.turn_sigma_frac,
            },
        },
        "limits": {
            "horizon_s": limits.horizon_s,
            "time_pressure_horizon_s": limits.time_pressure_horizon_s,
            "budget": limits.budget,
        },
        "recognition": {
            "miss_rate": recognition.miss_rate,
            "false_alarm_rate": recognition.false_alarm_rate,
            "misread_rate": recognition.misread_rate,
        },
        "model": model.to_spec(),
        "targets": [target(t) for t in targets],
    }


def scenario_json(scenario: Scenario, aliases: list[str] | None = None) -> dict[str, Any]:
    """The completed JSON form of a loaded scenario."""
    return scenario_to_json_dict(
        scenario.id,
        scenario.description,
        aliases or [],
        scenario.dt_s,
        scenario.workspace,
        scenario.agent,
        scenario.start_pose,
        scenario.sensors,
        scenario.limits,
        scenario.recognition,
        scenario.model,
        scenario.targets,
        scenario.start_region,
    )


def content_hash(normal: Mapping[str, Any]) -> str:
    """sha256 of the canonical JSON text (sorted keys, no whitespace) minus the `aliases` list."""
    body = {k: v for k, v in normal.items() if k != "aliases"}
    text = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return "sha256:" + hashlib.sha256(text.encode()).hexdigest()


# ------------------------------------------------------------------------------------------------
def _shipped_dir() -> Any:
    return resources.files("sim") / "scenarios"


def shipped_scenarios() -> dict[str, dict[str, Any]]:
    """Shipped scenario name → {"aliases": [...], "description": ..., "file": ...}."""
    out = {}
    for entry in sorted(_shipped_dir().iterdir(), key=lambda p: p.name):
        if entry.name.endswith(".json"):
            data = json.loads(entry.read_text())
            out[data["id"]] = {
                "aliases": data.get("aliases", []),
                "description": data.get("description", ""),
                "file": entry.name,
                "targets": len(data.get("targets", [])),
            }
    return out


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name or alias, or a scenario file by path."""
    text_name = str(name_or_path)
    path = Path(text_name)
    if text_name.endswith(".json") or path.exists() or "/" in text_name:
        if not path.exists():
            raise ScenarioError(f"{text_name}: no such scenario file")
        return parse_scenario(_read_json(path.read_text(), str(path)), str(path))
    shipped = shipped_scenarios()
    for sid, info in shipped.items():
        if text_name == sid or text_name in info["aliases"]:
            entry = _shipped_dir() / info["file"]
            return parse_scenario(_read_json(entry.read_text(), info["file"]), info["file"])
    names = sorted([*shipped, *(a for i in shipped.values() for a in i["aliases"])])
    raise ScenarioError(f"unknown scenario {text_name!r}; shipped scenarios are {names}, or give a file path")


def _read_json(text: str, source: str) -> Any:
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise ScenarioError(
            f"{source}: line {exc.lineno} column {exc.colno}: invalid JSON: {exc.msg}"
        ) from None


def with_random_start(scenario: Scenario) -> Scenario:
    """The scenario with a start region over its whole free workspace and any heading (`bench --start
    random`): each episode's start pose is then drawn from its seed. A scenario that has a start region
    keeps it. The result is another scenario, with its own content hash."""
    if scenario.start_region is not None:
        return scenario
    doc = scenario_json(scenario)
    r = scenario.agent.radius_m
    ws = scenario.workspace
    doc["agent"]["start_region"] = {
        "box_m": [r, r, ws.width_m - r, ws.height_m - r],
        "theta_deg": [-180, 180],
    }
    return parse_scenario(doc, f"{scenario.source} (random start)")
