"""The first-person scene's drawing on a real viser server, seen by a headless client: what a draw sends
(a target in a few nodes, walls updated in place, a camera only when it moved) (app/live/first_person.py;
the cache of viser's prop hints it relies on is tested with app/live/viser_internals.py)."""

from __future__ import annotations

import contextlib
import io
import math
import time

import numpy as np
import pytest
import viser

from app.live.first_person import (
    FOG_FAR_FACTOR,
    FOG_LOOK_DOWN_RAD,
    LOOK_DOWN_RAD,
    OBJECT_SIZE_M,
    PEDESTAL_HEIGHT_M,
    VERTICAL_FOV_RAD,
    FirstPersonScene,
    TargetLook,
    ViewContent,
    bearing_deg,
    fog_depths,
    stand_mesh,
)
from testkit.viser_probe.client import open_probe


@contextlib.contextmanager
def _scene(fog_radius_m=None):
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    probe = open_probe(f"ws://127.0.0.1:{server.get_port()}")
    deadline = time.monotonic() + 10
    while not server.get_clients():
        assert time.monotonic() < deadline, "the probe never counted as connected"
        time.sleep(0.01)
    client = next(iter(server.get_clients().values()))
    view = FirstPersonScene(client, 1.6, (0.0, 0.0, 0.0), fog_radius_m)
    view.flush()
    try:
        yield view, probe
    finally:
        probe.close()
        with contextlib.redirect_stdout(io.StringIO()):
            server.stop()


@pytest.fixture
def scene():
    with _scene() as made:
        yield made


def test_under_fog_an_objects_label_is_below_its_plate_not_under_the_compass():
    look = TargetLook("K7", 0.8, 0.0, (0, None, None), True)
    for fog, above in ((None, True), (1.0, False)):
        with _scene(fog) as (view, probe):
            view.draw(ViewContent(b"", (look,), (0.0, 0.0, 0.0), fog))
            view.flush()
            probe.wait_for(lambda s: "/t/K7/label" in s.nodes, timeout_s=10)
            z = probe.snapshot().nodes["/t/K7/label"]["position"][2]
            assert (z > PEDESTAL_HEIGHT_M + OBJECT_SIZE_M) is above and (z < PEDESTAL_HEIGHT_M) is not above


def _walls(*segments) -> bytes:
    return np.asarray(segments, dtype=np.float32).tobytes()


def test_the_stand_is_one_closed_mesh_from_the_floor_to_the_plate():
    vertices, faces = stand_mesh()
    assert not vertices.flags.writeable and not faces.flags.writeable
    assert faces.max() < len(vertices) and faces.min() >= 0
    assert np.isclose(vertices[:, 2].min(), 0.0)
    assert np.isclose(vertices[:, 2].max(), PEDESTAL_HEIGHT_M + 0.01)
    assert np.hypot(vertices[:, 0], vertices[:, 1]).max() <= 0.2 + 1e-6


def test_a_target_is_a_few_nodes_and_walls_are_updated_in_place(scene):
    view, probe = scene
    look = TargetLook("K7", 2.0, 1.0, (0, 1, 0), True)
    view.draw(ViewContent(_walls((1, -1, 1, 1), (1, 1, 2, 1)), (look,), (0.0, 0.0, 0.0), 1.0))
    view.flush()
    probe.wait_for(lambda s: "/t/K7/label" in s.nodes and "/walls" in s.nodes, timeout_s=10)
    state = probe.snapshot()
    target_nodes = sorted(n for n in state.nodes if n.startswith("/t/K7/"))
    assert target_nodes == [f"/t/K7/{p}" for p in ("bands", "label", "object", "reach", "stand")]
    assert state.nodes["/t/K7"]["position"] == (2.0, 1.0, 0.0)
    created = state.nodes["/walls"]["created_t"]
    # new walls: the same nodes, new vertices
    view.draw(ViewContent(_walls((3, -1, 3, 1)), (look,), (0.0, 0.0, 0.0), 1.0))
    view.flush()
    probe.wait_for(lambda s: len(s.nodes["/walls"]["props"]["vertices"]) == 4, timeout_s=10)
    state = probe.snapshot()
    walls = state.nodes["/walls"]
    assert walls["created_t"] == created and walls["n_updates"] >= 1
    assert np.allclose(walls["props"]["vertices"][:, 0], 3.0)
    assert len(walls["props"]["faces"]) == 2
    # out of view: removed, every node of it
    view.draw(ViewContent(b"", (), (0.0, 0.0, 0.0), 1.0))
    view.flush()
    probe.wait_for(lambda s: "/walls" not in s.nodes and "/t/K7" not in s.nodes, timeout_s=10)
    state = probe.snapshot()
    assert not [n for n in state.nodes if n.startswith("/t/") or n in ("/walls", "/baseboard")]


def test_a_camera_is_sent_only_when_it_moved(scene):
    view, probe = scene
    assert view.set_camera((0.0, 0.0, 0.0)) is False  # the pose the scene was made at
    assert view.set_camera((0.5, 0.0, 0.1)) is True
    view.flush()
    probe.wait_for(lambda s: s.camera.get("position", [0])[0] == pytest.approx(0.5), timeout_s=10)
    state = probe.snapshot()
    frames = len(state.frames)
    assert view.set_camera((0.5, 0.0, 0.1)) is False
    view.flush()  # nothing queued since the last flush: nothing sent
    time.sleep(0.3)
    assert len(probe.snapshot().frames) == frames


def test_under_fog_the_ground_near_the_feet_and_everything_within_the_radius_are_clear():
    """Three.js's linear fog runs on depth along the camera's axis (fog_depths). In the human study
    (eye 1.6 m, fog 1 m): the view's lower edge meets the floor within the fog radius, the floor and
    eye-level points within the radius lie nearer than the fog's start, and the floor is fogged out by
    1.5 times the radius; an object in reach (0.35 m below the eyes, 0.5-1 m away) is within 15° of the
    view's centre, vertically."""
    eye_m, radius_m, p = 1.6, 1.0, FOG_LOOK_DOWN_RAD
    near, far = fog_depths(radius_m, eye_m, p)

    def depth(d_m: float, below_eye_m: float) -> float:  # a point d ahead, below the eyes
        return d_m * math.cos(p) + below_eye_m * math.sin(p)

    lower_edge_rad = p + VERTICAL_FOV_RAD / 2
    floor_from_m = eye_m / math.tan(lower_edge_rad)
    assert floor_from_m < 0.9 * radius_m  # the ground near the feet is in view
    for d in np.linspace(floor_from_m, radius_m, 9):
        assert depth(d, eye_m) <= near + 1e-9  # the floor within the radius: clear
    for d in np.linspace(0.1, radius_m, 10):
        assert depth(d, 0.0) < near and depth(d, -(2.4 - eye_m)) < near  # walls, bottom to top
    assert math.isclose(depth(FOG_FAR_FACTOR * radius_m, eye_m), far)
    object_below_m = eye_m - (PEDESTAL_HEIGHT_M + OBJECT_SIZE_M / 2)
    for d in (0.5, 0.75, 1.0):
        assert abs(math.atan2(object_below_m, d) - p) < math.radians(15), d
    # without fog, the gaze the camera had: the horizon in view
    assert LOOK_DOWN_RAD < VERTICAL_FOV_RAD / 2


def test_an_objects_bearing_is_relative_to_the_heading_positive_to_the_left_in_5_degree_steps():
    assert bearing_deg((0.0, 0.0, 0.0), (1.0, 1.0)) == 45
    assert bearing_deg((0.0, 0.0, math.pi / 2), (1.0, 0.0)) == -90  # facing +y, the point to the right
    assert bearing_deg((2.0, 3.0, 0.3), (2.0 + math.cos(0.3), 3.0 + math.sin(0.3))) == 0
    assert abs(bearing_deg((0.0, 0.0, math.pi), (1.0, -0.01))) == 180  # behind: never past ±180
    assert bearing_deg((0.0, 0.0, 0.0), (1.0, math.tan(math.radians(22)))) == 20
    assert bearing_deg((0.0, 0.0, 0.0), (1.0, math.tan(math.radians(23)))) == 25
