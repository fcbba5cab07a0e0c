"""The first-person scene's drawing on a real viser server, seen by a headless client: what a draw sends
(a target in a few nodes, walls updated in place, a camera only when it moved) (app/live/first_person.py;
the cache of viser's prop hints it relies on is tested with app/live/viser_internals.py)."""

from __future__ import annotations

import contextlib
import io
import time

import numpy as np
import pytest
import viser

from app.live.first_person import (
    PEDESTAL_HEIGHT_M,
    FirstPersonScene,
    TargetLook,
    ViewContent,
    stand_mesh,
)
from testkit.viser_probe.client import open_probe


@pytest.fixture
def scene():
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    probe = open_probe(f"ws://127.0.0.1:{server.get_port()}")
    deadline = time.monotonic() + 10
    while not server.get_clients():
        assert time.monotonic() < deadline, "the probe never counted as connected"
        time.sleep(0.01)
    client = next(iter(server.get_clients().values()))
    view = FirstPersonScene(client, 1.6, (0.0, 0.0, 0.0))
    view.flush()
    yield view, probe
    probe.close()
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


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
