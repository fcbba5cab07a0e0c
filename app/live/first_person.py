"""A participant's first-person view: what their S_P shows now, and nothing else, in their own scene.

The privacy rule is enforced here, in one place: `view_content` takes the episode's true state and
returns only what the participant may see; `FirstPersonScene` draws exactly that into the participant's
client scene (`client.scene`, which viser sends to that client alone).

| sent | what |
|---|---|
| floor | a large tiled floor in the display frame, centred on the start (it says nothing about the |
|       | workspace's size or walls) |
| sky, fog | a sky (a fixed gradient behind everything); under fog, linear fog over a fog-coloured sky |
|          | that leaves everything within the fog radius clear (`fog_depths`: the floor ahead clear to |
|          | the radius, gone at `FOG_FAR_FACTOR` times it), finer floor tiles, and the gaze lowered to |
|          | `FOG_LOOK_DOWN_RAD`, so that the ground near the feet is in view and flows past as the |
|          | participant moves, and an object in reach sits near the view's centre; sent once |
| lights | viser's default lights, without shadows (software WebGL draws faster without) |
| `/walls`, `/baseboard` | the wall surfaces S_P's depth rays hit now: between two neighbouring rays |
|          | that both hit (and whose hit points are less than `WALL_GAP_M` apart) a vertical panel from |
|          | one hit point to the other, `WALL_HEIGHT_M` high above a dark baseboard, flat-shaded; so only |
|          | what is in view with line of sight, within S_P's radius (the fog radius under fog); re-sent |
|          | when it changes |
| `/t/<label>` | each target in S_P with line of sight now: a stand and the object as active training |
|              | draws it (`static/js/steps/active_training.js`), showing only the features revealed so |
|              | far — shape unrevealed: a cylinder, colour unrevealed: grey, stripes once revealed |
|              | striped; the label counts the features read (`K7 ●○○`); a yellow ring when it is in |
|              | S_I; removed when it leaves the view |
| camera | at eye height on the avatar, looking along its heading, `LOOK_DOWN_RAD` down |
|        | (`FOG_LOOK_DOWN_RAD` under fog); sent when it moved |

Never sent: class labels, unrevealed feature values, targets or walls outside the view, target ids (each
target gets a per-trial opaque label at first sight), the number of targets, the seed, the scenario's id.
All positions go through a per-trial random rigid `DisplayFrame`, so coordinates do not tell where in the
workspace the participant is either.
"""

from __future__ import annotations

import functools
import math
import string
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import viser

from app.live import viser_internals
from sim.conditions import Condition
from sim.interface import Observation, TaskInfo
from sim.world import Scenario

WALL_HEIGHT_M = 2.4  # above eye height: the 2D line-of-sight model means nobody sees over a wall
BASEBOARD_M = 0.12  # a dark strip where wall meets floor: it shows where the wall stands and how high it is
WALL_GAP_M = 0.5  # hit points farther apart than this are on different surfaces: no panel between them
PEDESTAL_HEIGHT_M = 1.1
OBJECT_SIZE_M = 0.3
LOOK_DOWN_RAD = math.radians(14)  # targets sit below eye height
# Under fog the view reaches ~1 m: looking 32° down puts the floor from ~0.85 m ahead in view (the view's
# lower edge is 62° down) and an object in reach (0.35 m below the eyes, 0.5-1 m away: 19-35° down) near
# the centre; the horizon stays just above the view's top edge.
FOG_LOOK_DOWN_RAD = math.radians(32)
FOG_FAR_FACTOR = 1.5  # the floor ahead fades from the fog radius to 1.5 times it
VERTICAL_FOV_RAD = math.radians(60)  # ≈ 90° across a 16:9 view, S_P's angle
GREY = (170, 170, 170)  # an unrevealed colour, as active training draws it (#aaa)
PALETTE = ((212, 40, 40), (40, 89, 230), (240, 190, 30), (40, 170, 80))  # red, blue as in active training
WALL_RGB = (214, 205, 188)
BASEBOARD_RGB = (92, 84, 74)
STAND_RGB = (74, 72, 70)
REACH_RGB = (250, 200, 0)
FLOOR_RGB, TILE_LINE_RGB, TILE_SECTION_RGB = (181, 170, 152), (156, 146, 130), (134, 125, 111)
SKY_TOP_RGB, SKY_HORIZON_RGB = (168, 196, 226), (236, 240, 244)
FOG_RGB = (204, 208, 212)


@dataclass(frozen=True)
class DisplayFrame:
    """A rigid transform world → display, drawn per trial: rotation, then translation."""

    rotation_rad: float
    dx_m: float
    dy_m: float

    @classmethod
    def random(cls, rng: np.random.Generator) -> DisplayFrame:
        return cls(
            float(rng.uniform(0, 2 * math.pi)), float(rng.uniform(-50, 50)), float(rng.uniform(-50, 50))
        )

    def point(self, x_m: float, y_m: float) -> tuple[float, float]:
        c, s = math.cos(self.rotation_rad), math.sin(self.rotation_rad)
        return c * x_m - s * y_m + self.dx_m, s * x_m + c * y_m + self.dy_m

    def points(self, xy: np.ndarray) -> np.ndarray:
        c, s = math.cos(self.rotation_rad), math.sin(self.rotation_rad)
        return xy @ np.array([[c, s], [-s, c]]) + (self.dx_m, self.dy_m)

    def heading(self, theta_rad: float) -> float:
        return theta_rad + self.rotation_rad


class OpaqueLabels:
    """Per-trial labels for targets, given at first sight in a random order (`K7`, `B2`, ...)."""

    def __init__(self, rng: np.random.Generator) -> None:
        pool = [f"{a}{d}" for a in string.ascii_uppercase for d in range(1, 10)]
        self._pool = [pool[i] for i in rng.permutation(len(pool))]
        self._by_id: dict[str, str] = {}
        self._by_label: dict[str, str] = {}

    def label(self, target_id: str) -> str:
        label = self._by_id.get(target_id)
        if label is None:
            label = self._pool[len(self._by_id) % len(self._pool)]
            self._by_id[target_id] = label
            self._by_label[label] = target_id
        return label

    def target_id(self, label: str) -> str | None:
        """The target behind a label the page sent, or None (a label never shown is not a target)."""
        return self._by_label.get(label)


@dataclass(frozen=True)
class TargetLook:
    label: str
    x_m: float  # display frame
    y_m: float
    values: tuple[int | None, ...]  # per feature, the index of the revealed value (None: not revealed)
    in_active: bool


@dataclass(frozen=True)
class ViewContent:
    """Everything one participant's scene holds at one step (display frame)."""

    walls: bytes  # float32 (x0, y0, x1, y1) per wall panel, display frame (bytes: cheap to compare)
    targets: tuple[TargetLook, ...]
    pose: tuple[float, float, float]  # the avatar, display frame
    fog_radius_m: float | None = None  # the trial's fog (None: clear); the same at every step


def wall_panels(
    pose: tuple[float, float, float],
    depth_angles_rad: Sequence[float],
    depth_m: np.ndarray,
    max_range_m: float,
) -> np.ndarray:
    """(m, 4) world-frame segments (x0, y0, x1, y1): the surfaces the depth rays hit now, joined between
    neighbouring rays that both hit within `WALL_GAP_M` of each other."""
    x, y, theta = pose
    depth = np.asarray(depth_m, dtype=np.float64)
    angles = theta + np.asarray(depth_angles_rad)
    ends = np.stack([x + depth * np.cos(angles), y + depth * np.sin(angles)], 1)
    hit = depth < max_range_m - 1e-6
    joined = hit[:-1] & hit[1:] & (np.linalg.norm(ends[1:] - ends[:-1], axis=1) < WALL_GAP_M)
    return np.concatenate([ends[:-1][joined], ends[1:][joined]], axis=1)


class ViewBuilder:
    """Turns the episode's true state into one participant's `ViewContent` (see the module docstring)."""

    def __init__(self, scenario: Scenario, task: TaskInfo, frame: DisplayFrame, labels: OpaqueLabels) -> None:
        self._scenario = scenario
        self._positions = {t.id: (t.x_m, t.y_m) for t in scenario.targets}
        self._features = scenario.model.features
        self._depth_angles = task.depth_angles_rad
        self._radius_m = task.passive.radius_m
        self._fog_radius_m = self._radius_m if Condition.parse(task.condition).fog else None
        self.frame = frame
        self.labels = labels

    def bearing_deg(self, pose: tuple[float, float, float], target_id: str) -> int:
        """A target's direction from the avatar, relative to its heading (`bearing_deg`): for one in view."""
        return bearing_deg(pose, self._positions[target_id])

    def content(self, pose: tuple[float, float, float], obs: Observation) -> ViewContent:
        panels = wall_panels(pose, self._depth_angles, np.asarray(obs.depth_m), self._radius_m)
        ends = self.frame.points(panels.reshape(-1, 2)).reshape(-1, 4)
        walls = np.round(ends, 3).astype(np.float32).tobytes()
        looks = []
        for v in obs.visible:
            revealed = obs.revealed.get(v.id, ())
            values = tuple(
                f.index(revealed[i]) if i < len(revealed) else None for i, f in enumerate(self._features)
            )
            x, y = self.frame.point(*self._positions[v.id])
            looks.append(TargetLook(self.labels.label(v.id), round(x, 4), round(y, 4), values, v.in_active))
        x, y = self.frame.point(pose[0], pose[1])
        return ViewContent(walls, tuple(looks), (x, y, self.frame.heading(pose[2])), self._fog_radius_m)


def bearing_deg(pose: tuple[float, float, float], xy: tuple[float, float], step_deg: int = 5) -> int:
    """The direction of the point `xy` from the avatar, relative to its heading: degrees, positive to the
    left, rounded to `step_deg` (an object's bearing goes to the HUD when it changes: coarse keeps the
    messages few while turning)."""
    x, y, theta = pose
    b = math.degrees(math.atan2(xy[1] - y, xy[0] - x) - theta)
    b = (b + 180.0) % 360.0 - 180.0
    return int(step_deg * round(b / step_deg))


def camera_pose(
    pose: tuple[float, float, float], eye_height_m: float, look_down_rad: float = LOOK_DOWN_RAD
) -> tuple[np.ndarray, np.ndarray]:
    """Camera position and look-at point (display frame) for an avatar pose."""
    x, y, theta = pose
    position = np.array([x, y, eye_height_m])
    look_at = position + np.array([math.cos(theta), math.sin(theta), -math.tan(look_down_rad)])
    return position, look_at


def fog_depths(fog_radius_m: float, eye_height_m: float, look_down_rad: float) -> tuple[float, float]:
    """Where three.js's linear fog starts and is complete, for a fog of `fog_radius_m`. Its fog runs on a
    point's depth along the camera's axis, not its distance: a floor point `d` ahead of a camera at height
    `h` looking `p` down lies at depth d cos p + h sin p. So the fog starts at the depth of the floor at
    the fog radius (everything nearer is clear: floor, walls, objects — an eye-level point at the radius
    is at r cos p, nearer still) and is complete at the floor `FOG_FAR_FACTOR` times as far. Beyond the
    radius there is nothing but the floor to fade: walls and targets come only from within it."""
    c, s = math.cos(look_down_rad), math.sin(look_down_rad)
    return fog_radius_m * c + eye_height_m * s, FOG_FAR_FACTOR * fog_radius_m * c + eye_height_m * s


def _panels_mesh(walls: bytes, z0_m: float, z1_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertical quads (two triangles each, drawn double-sided) from `z0_m` to `z1_m`."""
    seg = np.frombuffer(walls, dtype=np.float32).reshape(-1, 4)
    n = len(seg)
    vertices = np.empty((n, 4, 3), dtype=np.float32)
    vertices[:, 0, :2], vertices[:, 1, :2] = seg[:, :2], seg[:, 2:]
    vertices[:, 2, :2], vertices[:, 3, :2] = seg[:, 2:], seg[:, :2]
    vertices[:, :2, 2], vertices[:, 2:, 2] = z0_m, z1_m
    base = (np.arange(n, dtype=np.uint32) * 4)[:, None]
    corners = np.array([0, 1, 2, 0, 2, 3], dtype=np.uint32)
    faces = (base + corners).reshape(-1, 3)
    return vertices.reshape(-1, 3), faces


def _cylinder_mesh(radius_m: float, z0_m: float, z1_m: float, segments: int = 16) -> tuple:
    """A closed cylinder about the z axis from `z0_m` to `z1_m`: (vertices, faces)."""
    a = np.linspace(0.0, 2 * math.pi, segments, endpoint=False)
    ring = np.stack([radius_m * np.cos(a), radius_m * np.sin(a)], 1)
    bottom = np.column_stack([ring, np.full(segments, z0_m)])
    top = np.column_stack([ring, np.full(segments, z1_m)])
    centres = np.array([[0.0, 0.0, z0_m], [0.0, 0.0, z1_m]])
    vertices = np.concatenate([bottom, top, centres]).astype(np.float32)
    i = np.arange(segments)
    j = (i + 1) % segments
    cb, ct = 2 * segments, 2 * segments + 1
    faces = np.concatenate(
        [
            np.stack([i, j, segments + j], 1),
            np.stack([i, segments + j, segments + i], 1),
            np.stack([np.full(segments, cb), j, i], 1),
            np.stack([np.full(segments, ct), segments + i, segments + j], 1),
        ]
    ).astype(np.uint32)
    return vertices, faces


def _merged(*meshes: tuple) -> tuple[np.ndarray, np.ndarray]:
    vertices, faces, offset = [], [], 0
    for v, f in meshes:
        vertices.append(v)
        faces.append(f + offset)
        offset += len(v)
    v, f = np.concatenate(vertices), np.concatenate(faces)
    v.flags.writeable = f.flags.writeable = False
    return v, f


@functools.cache
def stand_mesh() -> tuple[np.ndarray, np.ndarray]:
    """A target's stand in one mesh: a foot, a post and a plate the object sits on (a pillar would read
    as a wall). One node instead of three: creating a node is most of what drawing a target costs."""
    return _merged(
        _cylinder_mesh(0.2, 0.0, 0.03),
        _cylinder_mesh(0.035, 0.0, PEDESTAL_HEIGHT_M),
        _cylinder_mesh(0.17, PEDESTAL_HEIGHT_M - 0.01, PEDESTAL_HEIGHT_M + 0.01),
    )


@functools.cache
def bands_mesh() -> tuple[np.ndarray, np.ndarray]:
    """A striped object's three dark bands, in one mesh (relative to the object's centre)."""
    r = OBJECT_SIZE_M * 0.53
    return _merged(*(_cylinder_mesh(r, dz - 0.0125, dz + 0.0125) for dz in (-0.08, 0.0, 0.08)))


class FirstPersonScene:
    """Draws `ViewContent` into one client's own scene. Feature order: the scenario's (shape, colour,
    texture in the shipped study); value index 0/1 of a feature picks how it looks.

    Cost (a frame loop serves every participant of a worker): a camera message only when the pose moved;
    the walls' two meshes updated in place (new vertices and faces), not re-created; a target is 4–6
    nodes (its frame, stand, object, bands, reach ring, label)."""

    def __init__(
        self,
        client: viser.ClientHandle,
        eye_height_m: float,
        pose: tuple[float, float, float],
        fog_radius_m: float | None = None,
    ) -> None:
        viser_internals.cache_prop_hints()
        self._client = client
        self._eye_height_m = eye_height_m
        self._look_down_rad = LOOK_DOWN_RAD if fog_radius_m is None else FOG_LOOK_DOWN_RAD
        # an object's label above it; under fog, with the gaze lowered, that is under the compass: below
        # the plate instead
        self._label_z_m = PEDESTAL_HEIGHT_M + (OBJECT_SIZE_M + 0.15 if fog_radius_m is None else -0.25)
        self._walls: bytes | None = None
        # (/walls, /baseboard) while walls are drawn
        self._wall_handles: tuple[viser.MeshHandle, viser.MeshHandle] | None = None
        self._fog: tuple[float | None] | None = None  # the fog drawn, once known (first draw)
        self._targets: dict[str, TargetLook] = {}
        self._camera: tuple[tuple[float, ...], tuple[float, ...]] | None = None  # last sent
        self._unflushed = True  # something was queued since the last flush
        scene = client.scene
        scene.set_up_direction("+z")
        scene.configure_default_lights(enabled=True, cast_shadow=False)
        x, y, theta = pose
        # tiles around the first pose, in the display frame: they show motion, and nothing of the map
        scene.add_grid(
            "/floor",
            width=120.0,
            height=120.0,
            # finer under fog: the few metres in view still show the ground flowing past
            cell_size=0.5 if fog_radius_m is None else 0.25,
            section_size=2.0 if fog_radius_m is None else 1.0,
            position=(x, y, 0.0),
            wxyz=_yaw_wxyz(theta),
            plane="xy",
            plane_color=FLOOR_RGB,
            plane_opacity=1.0,
            cell_color=TILE_LINE_RGB,
            section_color=TILE_SECTION_RGB,
            cell_thickness=1.0,
            section_thickness=1.4,
            fade_distance=40.0,
            shadow_opacity=0.0,
            infinite_grid=False,
        )
        # viser's camera setters cost ~35 ms p99 at 20 participants; queuing the same messages on the
        # client's connection ~7 (app.live.viser_internals)
        viser_internals.queue_camera_setup(client, fov_rad=VERTICAL_FOV_RAD, up_direction=(0.0, 0.0, 1.0))
        self.set_camera(pose)

    def set_camera(self, pose: tuple[float, float, float]) -> bool:
        """Queue the camera for `pose`, if it moved since the last one sent; True if queued."""
        position, look_at = camera_pose(pose, self._eye_height_m, self._look_down_rad)
        camera = (tuple(float(v) for v in position), tuple(float(v) for v in look_at))
        if camera == self._camera:
            return False
        self._camera = camera
        viser_internals.queue_camera_pose(self._client, camera[0], camera[1])
        self._unflushed = True
        return True

    def _draw_sky(self, fog_radius_m: float | None) -> None:
        scene = self._client.scene
        if fog_radius_m is None:  # a gradient from the horizon up (the camera's pitch is fixed)
            rows = np.linspace(0.0, 1.0, 32)[:, None, None]
            sky = (1 - rows) * np.array(SKY_TOP_RGB) + rows * np.array(SKY_HORIZON_RGB)
            scene.set_background_image(np.repeat(sky, 4, axis=1).astype(np.uint8), format="png")
            scene.configure_fog(0.0, 1.0, enabled=False)
        else:
            scene.set_background_image(np.full((4, 4, 3), FOG_RGB, dtype=np.uint8), format="png")
            near_m, far_m = fog_depths(fog_radius_m, self._eye_height_m, self._look_down_rad)
            scene.configure_fog(near_m, far_m, color=_linear_rgb(FOG_RGB))

    def _draw_walls(self, walls: bytes) -> None:
        scene = self._client.scene
        if not walls:
            if self._wall_handles is not None:
                scene.remove_by_name("/walls")
                scene.remove_by_name("/baseboard")
                self._wall_handles = None
            return
        panels = _panels_mesh(walls, BASEBOARD_M, WALL_HEIGHT_M), _panels_mesh(walls, 0.0, BASEBOARD_M)
        if self._wall_handles is None:
            self._wall_handles = tuple(
                scene.add_mesh_simple(name, v, f, color=rgb, flat_shading=True, side="double")
                for name, (v, f), rgb in zip(
                    ("/walls", "/baseboard"), panels, (WALL_RGB, BASEBOARD_RGB), strict=True
                )
            )
            return
        for handle, (vertices, faces) in zip(self._wall_handles, panels, strict=True):
            handle.vertices = vertices  # a props update each (in draw's atomic block: the browser never
            handle.faces = faces  # draws new vertices with old faces): cheaper than a node created again

    def draw(self, content: ViewContent) -> None:
        """Draw what changed. One atomic block: the browser applies it at once, and viser's loop is woken
        once for it, not once per message (each wake-up is a system call, and the GIL may go with it)."""
        self._unflushed = True
        with self._client.atomic():
            self._draw(content)

    def _draw(self, content: ViewContent) -> None:
        scene = self._client.scene
        if self._fog != (content.fog_radius_m,):
            self._fog = (content.fog_radius_m,)
            self._draw_sky(content.fog_radius_m)
        if content.walls != self._walls:
            self._walls = content.walls
            self._draw_walls(content.walls)
        now = {t.label: t for t in content.targets}
        for label in [lb for lb in self._targets if lb not in now]:
            scene.remove_by_name(f"/t/{label}")
            del self._targets[label]
        for label, look in now.items():
            if self._targets.get(label) != look:
                if label in self._targets:
                    scene.remove_by_name(f"/t/{label}")
                self._draw_target(look)
                self._targets[label] = look

    def _draw_target(self, look: TargetLook) -> None:
        scene = self._client.scene
        base = f"/t/{look.label}"
        scene.add_frame(base, show_axes=False, position=(look.x_m, look.y_m, 0.0))
        vertices, faces = stand_mesh()
        scene.add_mesh_simple(f"{base}/stand", vertices, faces, color=STAND_RGB)
        shape, colour, texture = [*look.values, None, None, None][:3]
        rgb = GREY if colour is None else PALETTE[colour % len(PALETTE)]
        z = PEDESTAL_HEIGHT_M + OBJECT_SIZE_M / 2
        if shape is None:
            scene.add_cylinder(
                f"{base}/object",
                radius=OBJECT_SIZE_M / 2,
                height=OBJECT_SIZE_M,
                color=rgb,
                position=(0, 0, z),
            )
        elif shape == 0:
            scene.add_icosphere(f"{base}/object", radius=OBJECT_SIZE_M / 2, color=rgb, position=(0, 0, z))
        else:
            scene.add_box(f"{base}/object", color=rgb, dimensions=(OBJECT_SIZE_M,) * 3, position=(0, 0, z))
        if texture == 0:  # striped: dark bands around the object
            vertices, faces = bands_mesh()
            scene.add_mesh_simple(f"{base}/bands", vertices, faces, color=(25, 25, 25), position=(0, 0, z))
        if look.in_active:  # in reach: a ring round the plate, in view where the object is
            scene.add_cylinder(
                f"{base}/reach", radius=0.26, height=0.025, color=REACH_RGB,
                position=(0, 0, PEDESTAL_HEIGHT_M - 0.01),
            )  # fmt: skip
        n_read = sum(v is not None for v in look.values)
        scene.add_label(
            f"{base}/label",
            f"{look.label} {'●' * n_read}{'○' * (len(look.values) - n_read)}",
            position=(0.0, 0.0, self._label_z_m),
        )

    def flush(self) -> None:
        """Send what was queued now (a frame that queued nothing sends nothing)."""
        if self._unflushed:
            self._unflushed = False
            self._client.flush()


def _linear_rgb(rgb: tuple[int, int, int]) -> tuple[int, int, int]:
    """The colour to give viser's fog so that it shows as `rgb` (three.js takes the fog colour as linear
    and converts the frame to sRGB; the background image is shown as it is): the fog meets the sky."""
    c = np.asarray(rgb) / 255.0
    linear = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return tuple(int(v) for v in np.rint(linear * 255.0))


def _yaw_wxyz(theta_rad: float) -> tuple[float, float, float, float]:
    return (math.cos(theta_rad / 2), 0.0, 0.0, math.sin(theta_rad / 2))
