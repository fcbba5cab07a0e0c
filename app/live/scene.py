"""The observer's 3D view: one world per strategy, side by side in one viser scene.

| node | what | sent |
|---|---|---|
| `/floor`, `/walls` | floors; walls and furniture of every world, extruded with trimesh (one mesh) | once |
| `/lane{i}/label` | the strategy's name over its world | once |
| `/targets` | every world's targets as one batched mesh, coloured by state (`TARGET_COLOURS`) | on change |
| `/lane{i}/robot` | a frame at the robot's true pose; its children (body, S_P, S_I, fog ring) | each tick |
| `/lane{i}/robot/rays` | the depth rays, in the robot's frame (optional) | each tick |
| `/lane{i}/trail/{c}` | the path, in chunks of `TRAIL_CHUNK` points (only the last is re-sent) | each tick |

Worlds sit on a grid with `GAP_M` between them. Call `update` inside `server.atomic()` and `server.flush()`
after it (viser otherwise holds messages for its 1/60 s window). Nodes go through `server.scene`: every
observer of the run sees the same scene, which is what observers are for (participants' views, which
must stay private, are per-client scenes elsewhere).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import shapely
import trimesh
import viser

from sim.world import Scenario

GAP_M = 2.0
WALL_HEIGHT_M = 0.6
BOUNDARY_THICKNESS_M = 0.08
TRAIL_CHUNK = 64  # points per trail node: the live chunk is re-sent each tick, the others never
TRAIL_MIN_STEP_M = 0.05  # a trail point is added when the robot has moved this far
SECTOR_SEGMENTS = 24

# Target states, in order of precedence (a classified target shows its result whatever else holds).
UNSEEN, IN_VIEW, REVEALED, RIGHT, WRONG = range(5)
TARGET_COLOURS = np.array(  # saturated: viser's lights wash pale colours out to white
    [(70, 70, 70), (255, 185, 0), (20, 100, 255), (0, 165, 50), (225, 20, 20)], dtype=np.uint8
)
# One colour per lane, distinct up to 12 lanes (the table, the N_v plot and the 3D view use these; the
# page gets them in each lane's status). None is near the depth rays' colour or the target states'.
VIEW_ASPECT = 1.5  # the narrowest observer view framed whole (/watch at 800x600 is about 1.55)
LABEL_CHARS = 28  # about a world's width of 3D text at the overview's distance
LANE_COLOURS = (
    (230, 120, 30),  # orange
    (40, 120, 220),  # blue
    (150, 60, 200),  # purple
    (30, 170, 170),  # teal
    (200, 60, 120),  # raspberry
    (110, 110, 40),  # olive
    (140, 86, 60),  # brown
    (120, 200, 60),  # lime
    (20, 50, 110),  # navy
    (110, 190, 245),  # sky
    (245, 150, 200),  # pink
    (0, 110, 80),  # pine
)
RAY_COLOUR = (25, 25, 25)  # near-black thin lines: no lane's colour


def lane_colour_hex(i: int) -> str:
    r, g, b = LANE_COLOURS[i % len(LANE_COLOURS)]
    return f"#{r:02x}{g:02x}{b:02x}"


@dataclass(frozen=True)
class LaneView:
    """What one world shows at one tick (the true state: observers may see it)."""

    pose: tuple[float, float, float]  # x_m, y_m, θ_rad in the world
    target_states: np.ndarray  # (n_targets,) ints, one of the states above
    depth_m: np.ndarray | None  # ranges along `depth_angles_rad`, or None to hide the rays


def grid_shape(n: int) -> tuple[int, int]:
    """(columns, rows): up to three worlds in a row (the view is wide), then 2 × 2, then rows of three."""
    cols = n if n <= 3 else (2 if n == 4 else 3)
    return max(1, cols), max(1, math.ceil(n / max(1, cols)))


def _sector_fan(radius_m: float, angle_rad: float, z_m: float) -> tuple[np.ndarray, np.ndarray]:
    angles = np.linspace(-angle_rad / 2, angle_rad / 2, SECTOR_SEGMENTS + 1)
    rim = np.stack([radius_m * np.cos(angles), radius_m * np.sin(angles), np.full_like(angles, z_m)], 1)
    vertices = np.vstack([[0.0, 0.0, z_m], rim]).astype(np.float32)
    faces = np.array([[0, i, i + 1] for i in range(1, SECTOR_SEGMENTS + 1)], dtype=np.uint32)
    return vertices, faces


def _ring(radius_m: float, z_m: float, segments: int = 48) -> np.ndarray:
    a = np.linspace(0, 2 * math.pi, segments + 1)
    pts = np.stack([radius_m * np.cos(a), radius_m * np.sin(a), np.full_like(a, z_m)], 1)
    return np.stack([pts[:-1], pts[1:]], 1).astype(np.float32)


def world_mesh(scenario: Scenario, offsets_m: Sequence[tuple[float, float]]) -> trimesh.Trimesh:
    """The walls (the boundary and every obstacle) of each world, extruded and placed at its offset."""
    ws = scenario.workspace
    parts = []
    for ob in ws.obstacles:
        parts.append(trimesh.creation.extrude_polygon(shapely.Polygon(ob.vertices_m), WALL_HEIGHT_M))
    t = BOUNDARY_THICKNESS_M
    outer = shapely.box(-t, -t, ws.width_m + t, ws.height_m + t)
    inner = shapely.box(0.0, 0.0, ws.width_m, ws.height_m)
    parts.append(trimesh.creation.extrude_polygon(outer.difference(inner), WALL_HEIGHT_M))
    one = trimesh.util.concatenate(parts)
    placed = []
    for dx, dy in offsets_m:
        copy = one.copy()
        copy.apply_translation((dx, dy, 0.0))
        placed.append(copy)
    return trimesh.util.concatenate(placed)


def short_label(label: str, limit: int = LABEL_CHARS) -> str:
    """A lane's name over its world, cut to fit above it (the metrics table beside the view has it whole)."""
    return label if len(label) <= limit else label[: limit - 1].rstrip() + "…"


class ObserverScene:
    """Draws `labels` worlds of one scenario into a viser server and moves them with `update`."""

    def __init__(
        self,
        server: viser.ViserServer,
        scenario: Scenario,
        labels: Sequence[str],
        *,
        passive_radius_m: float,
        passive_angle_rad: float,
        active_radius_m: float,
        active_angle_rad: float,
        fog_radius_m: float | None,
        depth_angles_rad: Sequence[float],
    ) -> None:
        self.server = server
        self.scenario = scenario
        self.n_lanes = len(labels)
        ws = scenario.workspace
        cols, rows = grid_shape(self.n_lanes)
        self.offsets_m = [
            ((i % cols) * (ws.width_m + GAP_M), -(i // cols) * (ws.height_m + GAP_M))
            for i in range(self.n_lanes)
        ]
        self._depth_angles = np.asarray(depth_angles_rad, dtype=float)
        scene = server.scene
        scene.set_up_direction("+z")
        span_x = cols * ws.width_m + (cols - 1) * GAP_M
        span_y = rows * ws.height_m + (rows - 1) * GAP_M
        centre = (span_x / 2, ws.height_m - span_y / 2, 0.0)
        # the view is 1.5 to 2 times as wide as it is high (800x600 to wide screens): frame for the narrower
        span = max(span_x / VIEW_ASPECT, span_y)
        server.initial_camera.look_at = centre
        server.initial_camera.position = (centre[0], centre[1] - 0.3 * span, 0.85 * span)
        server.initial_camera.up = (0.0, 0.0, 1.0)

        floor = trimesh.util.concatenate(
            [
                trimesh.creation.box((ws.width_m, ws.height_m, 0.02)).apply_translation(
                    (dx + ws.width_m / 2, dy + ws.height_m / 2, -0.011)
                )
                for dx, dy in self.offsets_m
            ]
        )
        scene.add_mesh_simple("/floor", floor.vertices, floor.faces, color=(235, 232, 225), flat_shading=True)
        walls = world_mesh(scenario, self.offsets_m)
        scene.add_mesh_simple("/walls", walls.vertices, walls.faces, color=(120, 110, 100), flat_shading=True)

        targets = scenario.target_positions()
        # targets and robots are drawn big enough to see from the overview camera (true sizes are a few
        # pixels there): a target's radius ~2 % of the world's size, a heading arrow over each robot
        world_m = max(ws.width_m, ws.height_m)
        radius_m = min(max(0.02 * world_m, 0.04), 0.45)
        arrow_m = min(max(0.045 * world_m, 0.15), 1.0)
        self._n_targets = len(targets)
        positions = np.concatenate(
            [
                np.column_stack([targets + np.array([dx, dy]), np.full(len(targets), 1.5 * radius_m)])
                for dx, dy in self.offsets_m
            ]
        ).astype(np.float32)
        post = trimesh.creation.cylinder(radius=radius_m, height=3 * radius_m, sections=16)
        self._target_states = np.zeros(self.n_lanes * self._n_targets, dtype=np.int64)
        self._targets = scene.add_batched_meshes_simple(
            "/targets",
            post.vertices,
            post.faces,
            batched_wxyzs=np.tile([1.0, 0.0, 0.0, 0.0], (len(positions), 1)),
            batched_positions=positions,
            batched_colors=TARGET_COLOURS[self._target_states],
        )

        body = trimesh.creation.cylinder(radius=scenario.agent.radius_m, height=0.3)
        body.apply_translation((0, 0, 0.15))
        nose = trimesh.creation.box((scenario.agent.radius_m, 0.06, 0.06))
        nose.apply_translation((scenario.agent.radius_m, 0.0, 0.3))
        arrow_vertices = np.array(
            [
                [arrow_m, 0, 0],
                [-0.5 * arrow_m, 0.5 * arrow_m, 0],
                [-0.2 * arrow_m, 0, 0],
                [-0.5 * arrow_m, -0.5 * arrow_m, 0],
            ],
            dtype=np.float32,
        ) + np.float32([0, 0, WALL_HEIGHT_M + 0.05])
        arrow_faces = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.uint32)
        sp = _sector_fan(passive_radius_m, passive_angle_rad, 0.02)
        si = _sector_fan(active_radius_m, active_angle_rad, 0.03)
        self._robots = []
        self._rays = []
        self._trails: list[list[tuple[float, float]]] = []
        self._trail_nodes: list[int] = []
        self._trail_handles: list[Any] = []
        for i, label in enumerate(labels):
            dx, dy = self.offsets_m[i]
            colour = LANE_COLOURS[i % len(LANE_COLOURS)]
            scene.add_label(
                f"/lane{i}/label",
                short_label(label),
                position=(dx + ws.width_m / 2, dy + ws.height_m + 0.4, 0.8),
            )
            robot = scene.add_frame(f"/lane{i}/robot", show_axes=False)
            scene.add_mesh_simple(f"/lane{i}/robot/body", body.vertices, body.faces, color=colour)
            scene.add_mesh_simple(f"/lane{i}/robot/nose", nose.vertices, nose.faces, color=(30, 30, 30))
            scene.add_mesh_simple(
                f"/lane{i}/robot/arrow",
                arrow_vertices,
                arrow_faces,
                color=colour,
                side="double",
                cast_shadow=False,
            )
            scene.add_mesh_simple(
                f"/lane{i}/robot/passive", *sp, color=colour, opacity=0.18, side="double", cast_shadow=False
            )
            scene.add_mesh_simple(
                f"/lane{i}/robot/active", *si, color=colour, opacity=0.35, side="double", cast_shadow=False
            )
            if fog_radius_m is not None:
                scene.add_line_segments(
                    f"/lane{i}/robot/fog",
                    _ring(fog_radius_m, 0.05),
                    colors=(90, 90, 90),
                    thickness=1.5,
                    thickness_units="screen",
                )
            self._robots.append(robot)
            self._rays.append(None)
            self._trails.append([])
            self._trail_nodes.append(0)
            self._trail_handles.append(None)

    # ------------------------------------------------------------------------------------------
    def update(self, views: Sequence[LaneView]) -> None:
        states = np.concatenate([v.target_states for v in views]) if self._n_targets else self._target_states
        if not np.array_equal(states, self._target_states):
            self._target_states = states.astype(np.int64)
            self._targets.batched_colors = TARGET_COLOURS[self._target_states]
        for i, view in enumerate(views):
            dx, dy = self.offsets_m[i]
            x, y, theta = view.pose
            robot = self._robots[i]
            robot.position = (x + dx, y + dy, 0.0)
            robot.wxyz = (math.cos(theta / 2), 0.0, 0.0, math.sin(theta / 2))
            self._draw_rays(i, view.depth_m)
            self._extend_trail(i, x + dx, y + dy)

    def _draw_rays(self, i: int, depth_m: np.ndarray | None) -> None:
        node = self._rays[i]
        if depth_m is None:
            if node is not None:
                node.remove()
                self._rays[i] = None
            return
        a = self._depth_angles
        ends = np.stack([depth_m * np.cos(a), depth_m * np.sin(a), np.full_like(a, 0.1)], 1)
        starts = np.zeros_like(ends)
        starts[:, 2] = 0.1
        points = np.stack([starts, ends], 1).astype(np.float32)
        if node is None:
            self._rays[i] = self.server.scene.add_line_segments(
                f"/lane{i}/robot/rays", points, colors=RAY_COLOUR, thickness=1.0, thickness_units="screen"
            )
        else:
            node.points = points

    def _extend_trail(self, i: int, x: float, y: float) -> None:
        trail = self._trails[i]
        if trail and math.hypot(x - trail[-1][0], y - trail[-1][1]) < TRAIL_MIN_STEP_M:
            return
        trail.append((x, y))
        if len(trail) < 2:
            return
        pts = np.array([(px, py, 0.05) for px, py in trail], dtype=np.float32)
        segments = np.stack([pts[:-1], pts[1:]], 1)
        handle = self._trail_handles[i]
        if handle is None:
            self._trail_handles[i] = self.server.scene.add_line_segments(
                f"/lane{i}/trail/{self._trail_nodes[i]}",
                segments,
                colors=LANE_COLOURS[i % len(LANE_COLOURS)],
                thickness=2.0,
                thickness_units="screen",
            )
        else:
            handle.points = segments
        if len(trail) >= TRAIL_CHUNK:
            # freeze this chunk; the next one starts where it ended
            self._trail_nodes[i] += 1
            self._trail_handles[i] = None
            self._trails[i] = [trail[-1]]

    def clear_trails(self) -> None:
        for i in range(self.n_lanes):
            for c in range(self._trail_nodes[i] + 1):
                self.server.scene.remove_by_name(f"/lane{i}/trail/{c}")
            self._trails[i] = []
            self._trail_nodes[i] = 0
            self._trail_handles[i] = None

    def follow(self, lane: int | None, pose: tuple[float, float, float] | None) -> None:
        """Point every observer's camera at a robot (from behind and above); lane None: the overview."""
        if lane is None or pose is None:
            self.overview()
            return
        dx, dy = self.offsets_m[lane]
        x, y, theta = pose[0] + dx, pose[1] + dy, pose[2]
        eye = (x - 4.0 * math.cos(theta), y - 4.0 * math.sin(theta), 4.0)
        self._set_cameras(eye, (x, y, 0.0))

    def overview(self) -> None:
        """Every observer's camera back to the start view over all the worlds."""
        initial = self.server.initial_camera
        self._set_cameras(tuple(initial.position), tuple(initial.look_at))

    def _set_cameras(self, eye: tuple[float, ...], look_at: tuple[float, ...]) -> None:
        for client in self.server.get_clients().values():
            try:
                with client.atomic():
                    client.camera.position = eye
                    client.camera.look_at = look_at
                    client.camera.up_direction = (0.0, 0.0, 1.0)
            except Exception:  # a client whose first camera report has not arrived yet
                continue
