"""Building blocks for worlds, and seeded generators of three families of scenarios.

The families: rooms and corridors (`generate_rooms_and_corridors`), a long corridor lined with rooms
(`generate_corridor_rooms`) and a perfect maze (`generate_maze`). Everything here returns scenario
dictionaries in the JSON form of `sim.scenario` (no file I/O); load them with
`sim.scenario.parse_scenario`. Each generator retries target placement until every target is observable
from reachable free space (`sim.reachability.reachability_report`). Target ids are shuffled with a fixed
seed (`scenario_dict`'s `id_seed`; the generator's own seed), never in placement order.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from sim.geometry import point_segment_distance, points_in_polygon
from sim.reachability import reachability_report
from sim.scenario import AGENT_DEFAULTS, default_model_spec, parse_scenario, scenario_json

Polygon = list[list[float]]
Region = tuple[float, float, float, float]

#: How many placements a generator tries before it gives up on making every target observable.
PLACEMENT_ATTEMPTS = 50
#: The narrowest passage, door excepted, that a generator builds: the robot's 0.4 m body plus room for a
#: target 0.35 m from both walls (`place_targets`' default clearance).
MIN_PASSAGE_M = 1.0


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


def clip_to_workspace(polygons: Sequence[Polygon], width_m: float, height_m: float) -> list[Polygon]:
    """Axis-aligned rectangles clipped to the workspace, those left without area dropped: the outer walls
    are the workspace boundary itself, so a wall may run up to it (or past it) and be cut there."""
    clipped = [[[min(max(x, 0.0), width_m), min(max(y, 0.0), height_m)] for x, y in p] for p in polygons]
    return [p for p in clipped if abs(p[1][0] - p[0][0]) > 1e-9 and abs(p[2][1] - p[1][1]) > 1e-9]


def _observable_scenario(
    rng: np.random.Generator,
    seed: int,
    scenario_id: str,
    description: str,
    width_m: float,
    height_m: float,
    obstacles: list[dict[str, Any]],
    start: tuple[float, float, float],
    n_targets: int,
    *,
    regions: Sequence[Region],
    keep_away: Sequence[tuple[float, float, float]] = (),
) -> dict[str, Any]:
    """Place targets (`place_targets`) until every one is observable from reachable free space, and return
    that scenario: a world whose target cannot be seen is no hunt. Gives up after PLACEMENT_ATTEMPTS."""
    for _ in range(PLACEMENT_ATTEMPTS):
        positions = place_targets(
            rng, obstacles, width_m, height_m, n_targets, regions=regions, keep_away=keep_away
        )
        data = scenario_dict(
            scenario_id, description, width_m, height_m, obstacles, positions, start, id_seed=seed
        )
        if not reachability_report(parse_scenario(data, data["id"])):
            return data
    raise ValueError(
        f"seed {seed}: could not place {n_targets} observable targets in {PLACEMENT_ATTEMPTS} attempts"
    )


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
    obstacles = obstacles_from(clip_to_workspace(polys, width_m, height_m))
    start = (1.0, (corridor_y0 + corridor_y1) / 2, 0.0)
    corridor = (0.0, corridor_y0, width_m, corridor_y1)
    return _observable_scenario(
        rng,
        seed,
        f"rooms-s{seed}-r{n_targets}",
        f"Generated rooms and corridors: {rows}×{cols} rooms, seed {seed}, {n_targets} targets.",
        width_m,
        height_m,
        obstacles,
        start,
        n_targets,
        regions=[*rooms, corridor],
        keep_away=[(start[0], start[1], 1.5)],
    )


def _check_seed_and_targets(seed: int, n_targets: int) -> None:
    if seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed}")
    if n_targets < 1:
        raise ValueError(f"n_targets must be >= 1, got {n_targets}")


def _check_positive(**lengths_m: float) -> None:
    """Each keyword a finite number > 0 (NaN fails too), else a ValueError naming it."""
    for name, value in lengths_m.items():
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"{name} must be a finite number > 0, got {value}")


def _box_gap_m(box_m: Polygon, x0: float, y0: float, x1: float, y1: float) -> float:
    """Distance between an axis-aligned box (as `rect` gives it) and the axis-aligned rectangle
    (x0, y0)–(x1, y1), which may be a segment; 0 where they touch or overlap."""
    (bx0, by0), (bx1, by1) = box_m[0], box_m[2]
    dx = max(0.0, bx0 - max(x0, x1), min(x0, x1) - bx1)
    dy = max(0.0, by0 - max(y0, y1), min(y0, y1) - by1)
    return math.hypot(dx, dy)


def generate_corridor_rooms(
    seed: int,
    n_targets: int,
    *,
    length_m: float = 40.0,
    width_m: float = 11.0,
    corridor_m: float = 3.0,
    rooms_per_side: int = 8,
    door_m: float = 1.0,
    thickness_m: float = 0.15,
    furniture_p: float = 0.3,
) -> dict[str, Any]:
    """A seeded world: a corridor along x through the middle of a `length_m` × `width_m` workspace, with
    `rooms_per_side` rooms on each side, each opening onto the corridor by one door of `door_m`.

    Rooms are closed to each other (full walls), so every room is a dead end off the corridor: the world
    tests how a strategy orders many small detours. Each door sits at a seeded place along its room's
    corridor wall. Each room gets a box of furniture with probability `furniture_p`, kept >= 1 m from
    its door (so the door stays passable), >= 0.6 m from the walls (so the robot's 0.4 m body can go
    round it) and >= 0.5 m from the room's centre (so every room keeps free floor there). Targets are
    spread round-robin over the rooms (alternating sides) and the corridor; the start is in the
    corridor at x = 1 m facing +x, and no target lies within 1.5 m of it.
    """
    _check_seed_and_targets(seed, n_targets)
    if rooms_per_side < 1:
        raise ValueError(f"rooms_per_side must be >= 1, got {rooms_per_side}")
    _check_positive(
        length_m=length_m, width_m=width_m, corridor_m=corridor_m, door_m=door_m, thickness_m=thickness_m
    )
    if not 0.0 <= furniture_p <= 1.0:
        raise ValueError(f"furniture_p must be a probability from 0 to 1, got {furniture_p}")
    if corridor_m - thickness_m < MIN_PASSAGE_M:
        raise ValueError(
            f"corridor_m must leave a passage of >= {MIN_PASSAGE_M:g} m between its walls "
            f"(corridor_m - thickness_m), got corridor_m={corridor_m:g}, thickness_m={thickness_m:g}"
        )
    room_w = length_m / rooms_per_side
    room_d = (width_m - corridor_m) / 2
    if room_d - thickness_m / 2 < MIN_PASSAGE_M:
        raise ValueError(
            f"width_m {width_m:g} leaves rooms {room_d:.3g} m deep beside the {corridor_m:g} m corridor; "
            f"give width_m >= {corridor_m + 2 * (MIN_PASSAGE_M + thickness_m / 2):g}"
        )
    if room_w - thickness_m < MIN_PASSAGE_M:
        raise ValueError(
            f"length_m {length_m:g} leaves rooms {room_w:.3g} m wide for rooms_per_side {rooms_per_side}; "
            f"give length_m >= {rooms_per_side * (MIN_PASSAGE_M + thickness_m):g} or fewer rooms_per_side"
        )
    min_door_m = 2 * AGENT_DEFAULTS["robot"]["radius_m"] + 0.2
    if door_m < min_door_m:
        raise ValueError(f"door_m must be >= {min_door_m:g} m for the robot's body to pass, got {door_m:g}")
    if door_m + 2 * thickness_m > room_w:
        raise ValueError(
            f"door_m must be narrower than a room: door_m + 2 × thickness_m <= length_m / rooms_per_side "
            f"= {room_w:.3g} m, got door_m={door_m:g}, thickness_m={thickness_m:g}"
        )
    rng = np.random.default_rng(seed)
    corridor_y0 = room_d
    corridor_y1 = room_d + corridor_m
    clear_m = 0.6  # furniture to walls: the robot's body (0.4 m) with room to spare
    polys: list[Polygon] = []
    rooms: list[Region] = []
    for y0, y1, y_wall in ((0.0, corridor_y0, corridor_y0), (corridor_y1, width_m, corridor_y1)):
        doors: list[tuple[float, float]] = []
        for c in range(rooms_per_side):
            x0, x1 = c * room_w, (c + 1) * room_w
            rooms.append((x0, y0, x1, y1))
            # The door keeps a wall stub of thickness_m/2 beside each partition wall.
            door_at = float(rng.uniform(x0 + door_m / 2 + thickness_m, x1 - door_m / 2 - thickness_m))
            doors.append((door_at, door_m))
            if c > 0:  # a full wall between this room and the previous one
                polys += wall(x0, y0, x0, y1, thickness_m=thickness_m)
            centre = ((x0 + x1) / 2, (y0 + y1) / 2)
            if rng.random() < furniture_p:
                for _ in range(20):  # a few tries; a room where no box fits keeps none
                    bw, bh = float(rng.uniform(0.6, 1.6)), float(rng.uniform(0.6, 1.6))
                    lo_x, hi_x = x0 + clear_m + bw / 2, x1 - clear_m - bw / 2
                    lo_y, hi_y = y0 + clear_m + bh / 2, y1 - clear_m - bh / 2
                    if lo_x > hi_x or lo_y > hi_y:
                        continue
                    piece = box(float(rng.uniform(lo_x, hi_x)), float(rng.uniform(lo_y, hi_y)), bw, bh)
                    near_door = _box_gap_m(piece, door_at - door_m / 2, y_wall, door_at + door_m / 2, y_wall)
                    if near_door >= 1.0 and _box_gap_m(piece, *centre, *centre) >= 0.5:
                        polys.append(piece)
                        break
        # One corridor wall per side, the whole length, cut by that side's doors.
        polys += wall(0.0, y_wall, length_m, y_wall, thickness_m=thickness_m, doors=doors)
    obstacles = obstacles_from(clip_to_workspace(polys, length_m, width_m))
    start = (1.0, (corridor_y0 + corridor_y1) / 2, 0.0)
    below, above = rooms[:rooms_per_side], rooms[rooms_per_side:]
    regions = [room for pair in zip(below, above, strict=True) for room in pair]
    return _observable_scenario(
        rng,
        seed,
        f"corridor-s{seed}-r{n_targets}",
        f"Generated corridor with rooms: a {length_m:g} m corridor {corridor_m:g} m wide with "
        f"{rooms_per_side} rooms on each side, each a dead end with one {door_m:g} m door; "
        f"seed {seed}, {n_targets} targets.",
        length_m,
        width_m,
        obstacles,
        start,
        n_targets,
        regions=[*regions, (0.0, corridor_y0, length_m, corridor_y1)],
        keep_away=[(start[0], start[1], 1.5)],
    )


Cell = tuple[int, int]


def maze_passages(rng: np.random.Generator, cells_x: int, cells_y: int) -> set[tuple[Cell, Cell]]:
    """The passages of a perfect maze on a `cells_x` × `cells_y` grid: pairs (a, b) of neighbouring cells
    (i, j), a < b, that form a spanning tree (one path between any two cells, so cells_x × cells_y − 1
    passages). A randomised depth-first search from cell (0, 0) (the recursive backtracker, iterative
    here), which gives long winding corridors and few short dead ends."""
    passages: set[tuple[Cell, Cell]] = set()
    visited = {(0, 0)}
    stack = [(0, 0)]
    while stack:
        i, j = stack[-1]
        options = [
            (a, b)
            for a, b in ((i + 1, j), (i - 1, j), (i, j + 1), (i, j - 1))
            if 0 <= a < cells_x and 0 <= b < cells_y and (a, b) not in visited
        ]
        if not options:
            stack.pop()
            continue
        step = options[int(rng.integers(len(options)))]
        passages.add(((i, j), step) if (i, j) < step else (step, (i, j)))
        visited.add(step)
        stack.append(step)
    return passages


def generate_maze(
    seed: int,
    n_targets: int,
    *,
    cells_x: int = 6,
    cells_y: int = 6,
    cell_m: float = 3.0,
    thickness_m: float = 0.15,
) -> dict[str, Any]:
    """A seeded world: a perfect maze of `cells_x` × `cells_y` square cells of `cell_m`.

    The passages are `maze_passages(np.random.default_rng(seed), cells_x, cells_y)`, a spanning tree, so
    there is exactly one way between any two cells and every wrong turn ends in a dead end: the world
    tests memory of where one has been. A passage is a whole cell side wide (minus the wall thickness);
    every other side between two cells is a wall, and the workspace edge is the outer wall. Walls in
    one line are merged into one piece and run on by half their thickness at each end, so corners
    close. The start is the centre of cell (0, 0) facing +x; targets are spread round-robin over the
    cells, none within 1 m of the start (less in cells under 3 m), so the robot does not start on one.
    """
    _check_seed_and_targets(seed, n_targets)
    for name, count in (("cells_x", cells_x), ("cells_y", cells_y)):
        if count < 1:
            raise ValueError(f"{name} must be >= 1, got {count}")
    _check_positive(cell_m=cell_m, thickness_m=thickness_m)
    if cell_m - thickness_m < MIN_PASSAGE_M:
        raise ValueError(
            f"cell_m must leave passages of >= {MIN_PASSAGE_M:g} m (cell_m - thickness_m), "
            f"got cell_m={cell_m:g}, thickness_m={thickness_m:g}"
        )
    rng = np.random.default_rng(seed)
    passages = maze_passages(rng, cells_x, cells_y)
    h = thickness_m / 2
    polys: list[Polygon] = []

    def runs(closed: Sequence[bool]) -> list[tuple[int, int]]:
        """The maximal runs [k0, k1) of consecutive True in `closed`."""
        out, k0 = [], None
        for k, shut in enumerate([*closed, False]):
            if shut and k0 is None:
                k0 = k
            elif not shut and k0 is not None:
                out.append((k0, k))
                k0 = None
        return out

    for i in range(1, cells_x):  # the line x = i · cell_m, between columns i − 1 and i
        closed = [((i - 1, j), (i, j)) not in passages for j in range(cells_y)]
        for j0, j1 in runs(closed):
            x = i * cell_m
            polys += wall(x, j0 * cell_m - h, x, j1 * cell_m + h, thickness_m=thickness_m)
    for j in range(1, cells_y):  # the line y = j · cell_m, between rows j − 1 and j
        closed = [((i, j - 1), (i, j)) not in passages for i in range(cells_x)]
        for i0, i1 in runs(closed):
            y = j * cell_m
            polys += wall(i0 * cell_m - h, y, i1 * cell_m + h, y, thickness_m=thickness_m)
    width_m, height_m = cells_x * cell_m, cells_y * cell_m
    obstacles = obstacles_from(clip_to_workspace(polys, width_m, height_m))
    start = (cell_m / 2, cell_m / 2, 0.0)
    # 1 m, or less in small cells, where it must leave cell (0, 0) room for its targets
    keep_away_m = min(1.0, cell_m / 2 - h - 0.35)
    cells = [
        (i * cell_m, j * cell_m, (i + 1) * cell_m, (j + 1) * cell_m)
        for j in range(cells_y)
        for i in range(cells_x)
    ]
    return _observable_scenario(
        rng,
        seed,
        f"maze-s{seed}-r{n_targets}",
        f"Generated maze: {cells_x}×{cells_y} cells of {cell_m:g} m, a perfect maze (one way between "
        f"any two cells, every wrong turn a dead end); seed {seed}, {n_targets} targets.",
        width_m,
        height_m,
        obstacles,
        start,
        n_targets,
        regions=cells,
        keep_away=[(start[0], start[1], keep_away_m)],
    )
