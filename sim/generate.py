"""Building blocks for worlds, and a seeded generator of rooms-and-corridors scenarios.

Everything here returns scenario dictionaries in the JSON form of `sim.scenario` (no file I/O); load
them with `sim.scenario.parse_scenario`. The generator retries target placement until every target is
observable from reachable free space (`sim.reachability.reachability_report`). Target ids are shuffled
with a fixed seed (`scenario_dict`'s `id_seed`; the generator's own seed), never in placement order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from sim.geometry import point_segment_distance, points_in_polygon
from sim.reachability import reachability_report
from sim.scenario import default_model_spec, parse_scenario, scenario_json

Polygon = list[list[float]]


def rect(x0: float, y0: float, x1: float, y1: float) -> Polygon:
    """Axis-aligned rectangle with corners (x0, y0), (x1, y1), counter-clockwise."""
    lo_x, hi_x, lo_y, hi_y = min(x0, x1), max(x0, x1), min(y0, y1), max(y0, y1)
    return [[lo_x, lo_y], [hi_x, lo_y], [hi_x, hi_y], [lo_x, hi_y]]


def box(cx: float, cy: float, w: float, h: float) -> Polygon:
    return rect(cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)


def wall(
    x0: float,
    y0: float,
    x1: float,
    y1: float,
    *,
    thickness_m: float = 0.15,
    doors: Sequence[tuple[float, float]] = (),
) -> list[Polygon]:
    """An axis-aligned wall from (x0, y0) to (x1, y1), cut by doors (centre along the wall, width).

    Door centres are distances from (x0, y0) along the wall. Returns the wall pieces as rectangles.
    """
    horizontal = abs(y1 - y0) < 1e-12
    if not horizontal and abs(x1 - x0) > 1e-12:
        raise ValueError(f"walls must be axis-aligned, got ({x0}, {y0}) -> ({x1}, {y1})")
    length = abs(x1 - x0) if horizontal else abs(y1 - y0)
    cuts = sorted((max(c - w / 2, 0.0), min(c + w / 2, length)) for c, w in doors)
    pieces, pos = [], 0.0
    for lo, hi in [*cuts, (length, length)]:
        if lo - pos > 1e-9:
            pieces.append((pos, lo))
        pos = max(pos, hi)
    h = thickness_m / 2
    out = []
    for lo, hi in pieces:
        if horizontal:
            sx = 1 if x1 >= x0 else -1
            out.append(rect(x0 + sx * lo, y0 - h, x0 + sx * hi, y0 + h))
        else:
            sy = 1 if y1 >= y0 else -1
            out.append(rect(x0 - h, y0 + sy * lo, x0 + h, y0 + sy * hi))
    return out


def obstacles_from(polygons: Sequence[Polygon], prefix: str = "wall") -> list[dict[str, Any]]:
    return [
        {"id": f"{prefix}-{i + 1}", "vertices_m": [[round(x, 6), round(y, 6)] for x, y in p]}
        for i, p in enumerate(polygons)
    ]


def place_targets(
    rng: np.random.Generator,
    obstacles: Sequence[dict[str, Any]],
    width_m: float,
    height_m: float,
    n: int,
    *,
    regions: Sequence[tuple[float, float, float, float]] | None = None,
    wall_clearance_m: float = 0.35,
    spacing_m: float = 1.0,
    keep_away: Sequence[tuple[float, float, float]] = (),
    max_tries: int = 20000,
) -> list[tuple[float, float]]:
    """Uniform positions in free space, spread round-robin over `regions` (x0, y0, x1, y1) if given.

    Each position is at least `wall_clearance_m` from every wall and `spacing_m` from the others, and
    outside each (x, y, radius) disc of `keep_away`.
    """
    polys = [np.array(o["vertices_m"], dtype=float) for o in obstacles]
    bounds = np.array([[0, 0], [width_m, 0], [width_m, height_m], [0, height_m]], dtype=float)
    a = np.concatenate([*polys, bounds]) if polys else bounds
    b = np.concatenate([*(np.roll(p, -1, axis=0) for p in polys), np.roll(bounds, -1, axis=0)])
    regions = list(regions) if regions else [(0.0, 0.0, width_m, height_m)]
    chosen: list[tuple[float, float]] = []
    tries = 0
    while len(chosen) < n:
        tries += 1
        if tries > max_tries:
            raise ValueError(f"could not place {n} targets with the given clearances (placed {len(chosen)})")
        x0, y0, x1, y1 = regions[len(chosen) % len(regions)]
        p = (float(rng.uniform(x0, x1)), float(rng.uniform(y0, y1)))
        pt = np.array([p])
        if point_segment_distance(pt, a, b).min() < wall_clearance_m:
            continue
        if any(points_in_polygon(pt, poly)[0] for poly in polys):
            continue
        if any(math.hypot(p[0] - q[0], p[1] - q[1]) < spacing_m for q in chosen):
            continue
        if any(math.hypot(p[0] - kx, p[1] - ky) < kr for kx, ky, kr in keep_away):
            continue
        chosen.append((round(p[0], 3), round(p[1], 3)))
    return chosen


def scenario_dict(
    scenario_id: str,
    description: str,
    width_m: float,
    height_m: float,
    obstacles: list[dict[str, Any]],
    targets: Sequence[tuple[float, float]],
    start: tuple[float, float, float],
    *,
    kind: str = "robot",
    horizon_s: float = 900.0,
    budget: int | None = None,
    aliases: Sequence[str] = (),
    body: dict[str, float] | None = None,
    extra: dict[str, Any] | None = None,
    id_seed: int = 0,
) -> dict[str, Any]:
    """The completed JSON form of a world. Targets keep the order of `targets`, but their ids `t01`… are
    shuffled with `id_seed` (a fixed seed, drawn apart from any placement), so an id does not say in which
    room or in which placement order a target lies."""
    order = np.random.default_rng(id_seed).permutation(len(targets))
    data: dict[str, Any] = {
        "format": "treasurehunt-scenario/1",
        "id": scenario_id,
        "description": description,
        "aliases": list(aliases),
        "dt_s": 0.1,
        "workspace": {"width_m": width_m, "height_m": height_m, "obstacles": obstacles},
        "agent": {
            "kind": kind,
            **(body or {}),
            "start_pose": {"x_m": start[0], "y_m": start[1], "theta_deg": start[2]},
        },
        "limits": {
            "horizon_s": horizon_s,
            "time_pressure_horizon_s": horizon_s / 2,
            "budget": len(targets) if budget is None else budget,
        },
        "model": default_model_spec(),
        "targets": [
            {"id": f"t{int(k) + 1:02d}", "position_m": [x, y]}
            for k, (x, y) in zip(order, targets, strict=True)
        ],
    }
    data.update(extra or {})
    # Write every default out, so that the file says what it means.
    return scenario_json(parse_scenario(data, scenario_id), list(aliases))


def generate_rooms_and_corridors(
    seed: int,
    n_targets: int,
    *,
    width_m: float = 20.0,
    height_m: float = 20.0,
    rows: int = 2,
    cols: int = 3,
    corridor_m: float = 2.0,
    door_m: float = 1.2,
    extra_door_p: float = 0.35,
    furniture_p: float = 0.5,
    thickness_m: float = 0.15,
) -> dict[str, Any]:
    """A seeded world: `rows` × `cols` rooms split by a corridor along x, with doors and furniture.

    The corridor runs the full width between the lower and upper halves of the rooms (with one row,
    it runs along the bottom). Every room has a door to the corridor; neighbouring rooms get a door
    between them with probability `extra_door_p`; each room gets a box of furniture with probability
    `furniture_p`. Targets are spread over the rooms and the corridor round-robin.
    """
    if n_targets < 1:
        raise ValueError(f"--targets must be >= 1, got {n_targets}")
    if rows < 1 or cols < 1:
        raise ValueError(f"rows and cols must be >= 1, got rows={rows}, cols={cols}")
    rng = np.random.default_rng(seed)
    lower_rows = rows // 2 if rows > 1 else 0
    upper_rows = rows - lower_rows
    corridor_y0 = (height_m - corridor_m) * lower_rows / rows
    corridor_y1 = corridor_y0 + corridor_m
    room_w = width_m / cols
    polys: list[Polygon] = []
    rooms: list[tuple[float, float, float, float]] = []
    bands = []
    if lower_rows:
        h = corridor_y0 / lower_rows
        bands += [(i * h, (i + 1) * h, i == lower_rows - 1, "below") for i in range(lower_rows)]
    h = (height_m - corridor_y1) / upper_rows
    bands += [(corridor_y1 + i * h, corridor_y1 + (i + 1) * h, i == 0, "above") for i in range(upper_rows)]
    for y0, y1, touches_corridor, side in bands:
        for c in range(cols):
            rooms.append((c * room_w, y0, (c + 1) * room_w, y1))
            if c > 0:  # wall between this room and the previous one
                doors = [((y1 - y0) / 2, door_m)] if rng.random() < extra_door_p else []
                polys += wall(c * room_w, y0, c * room_w, y1, thickness_m=thickness_m, doors=doors)
            if touches_corridor:
                y_wall = y1 if side == "below" else y0
                door_at = float(rng.uniform(door_m, room_w - door_m))
                polys += wall(
                    c * room_w,
                    y_wall,
                    (c + 1) * room_w,
                    y_wall,
                    thickness_m=thickness_m,
                    doors=[(door_at, door_m)],
                )
            else:
                y_wall = y1 if side == "below" else y0
                doors = [(float(rng.uniform(door_m, room_w - door_m)), door_m)]
                polys += wall(
                    c * room_w, y_wall, (c + 1) * room_w, y_wall, thickness_m=thickness_m, doors=doors
                )
            if rng.random() < furniture_p:
                bw, bh = float(rng.uniform(0.6, 1.6)), float(rng.uniform(0.6, 1.6))
                cx = float(rng.uniform(c * room_w + 1.5 + bw / 2, (c + 1) * room_w - 1.5 - bw / 2))
                cy = float(rng.uniform(y0 + 1.5 + bh / 2, y1 - 1.5 - bh / 2))
                polys.append(box(cx, cy, bw, bh))
    # Clip wall pieces to the workspace (outer walls are the boundary itself).
    polys = [[[min(max(x, 0.0), width_m), min(max(y, 0.0), height_m)] for x, y in p] for p in polys]
    polys = [p for p in polys if abs(p[1][0] - p[0][0]) > 1e-9 and abs(p[2][1] - p[1][1]) > 1e-9]
    obstacles = obstacles_from(polys)
    start = (1.0, (corridor_y0 + corridor_y1) / 2, 0.0)
    corridor = (0.0, corridor_y0, width_m, corridor_y1)
    regions = [*rooms, corridor]
    for _ in range(50):
        positions = place_targets(
            rng,
            obstacles,
            width_m,
            height_m,
            n_targets,
            regions=regions,
            keep_away=[(start[0], start[1], 1.5)],
        )
        data = scenario_dict(
            f"rooms-s{seed}-r{n_targets}",
            f"Generated rooms and corridors: {rows}×{cols} rooms, seed {seed}, {n_targets} targets.",
            width_m,
            height_m,
            obstacles,
            positions,
            start,
            id_seed=seed,
        )
        if not reachability_report(parse_scenario(data, data["id"])):
            return data
    raise ValueError(f"seed {seed}: could not place {n_targets} observable targets in 50 attempts")
