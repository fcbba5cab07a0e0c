"""The headless viser client (testkit/viser_probe/) against a real in-process viser.ViserServer."""

from __future__ import annotations

import asyncio
import gc
import threading
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest
import viser
import viser._messages as viser_messages

from testkit.viser_probe.camera import CameraSpec
from testkit.viser_probe.client import ViserProbe, open_probe, probe_scene
from testkit.viser_probe.scene import ProbeState
from testkit.viser_probe.wire import ProbeDecodeError, decode_frame


@pytest.fixture
def server() -> Iterator[viser.ViserServer]:
    srv = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    try:
        yield srv
    finally:
        srv.stop()


def ws_url(server: viser.ViserServer) -> str:
    return f"ws://127.0.0.1:{server.get_port()}"


def poll(condition: Callable[[], object], timeout_s: float, what: str) -> object:
    """Poll server-side state (which the probe cannot wait on) until truthy."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value:
            return value
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout_s}s waiting for {what}")
        time.sleep(0.005)


def test_initial_replay_is_decoded(server: viser.ViserServer) -> None:
    server.scene.add_box("/box", color=(255, 0, 0), dimensions=(1.0, 2.0, 3.0), position=(1.0, 2.0, 3.0))

    state = probe_scene(ws_url(server))

    assert state.replay_done
    box = state.nodes["/box"]
    assert box["type"] == "BoxMessage"
    assert box["owner"] == "" and box["virtual"] is False
    assert box["props"]["dimensions"] == [1.0, 2.0, 3.0]
    assert box["props"]["color"] == [255, 0, 0]
    assert box["position"] == (1.0, 2.0, 3.0)
    assert box["wxyz"] == (1.0, 0.0, 0.0, 0.0)
    assert box["visible"] is True
    # viser's built-in world axes: created, then hidden.
    assert state.nodes["/WorldAxes"]["visible"] is False
    types = {m["type"] for m in state.messages}
    assert {"BoxMessage", "SetPositionMessage", "SetSceneNodeVisibilityMessage", "ReplayDoneMessage"} <= types
    # Every message carries its receive time and frame; frames add up to raw_bytes.
    assert all(isinstance(m["_t"], float) and 0 <= m["_frame"] < len(state.frames) for m in state.messages)
    assert [m["_t"] for m in state.messages] == sorted(m["_t"] for m in state.messages)
    assert state.raw_bytes == sum(f.size for f in state.frames) > 0
    # The server stamps frames with its perf_counter: in-process that is the probe's clock.
    for frame in state.frames:
        assert 0.0 <= frame.t - frame.server_t < 5.0


def test_scene_changes_are_tracked(server: viser.ViserServer) -> None:
    rng = np.random.default_rng(0)
    n = 7  # 7 * 3 float32 = 84 bytes: the next binary buffer needs alignment padding
    with open_probe(ws_url(server)) as probe:
        probe.wait_for(lambda s: s.replay_done, 5.0, description="the initial replay")

        box = server.scene.add_box("/box", color=(10, 20, 30), dimensions=(0.2, 0.2, 0.2))
        positions = rng.uniform(-5, 5, size=(n, 3)).astype(np.float32)
        wxyzs = np.tile(np.array([1.0, 0.0, 0.0, 0.0], np.float32), (n, 1))
        vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
        faces = np.array([[0, 1, 2]], np.uint32)
        batched = server.scene.add_batched_meshes_simple("/bm", vertices, faces, wxyzs, positions)
        label = server.scene.add_label("/lab", "hello probe", position=(0.0, 0.0, 1.5))
        segments = rng.uniform(-1, 1, size=(5, 2, 3)).astype(np.float32)
        server.scene.add_line_segments("/lines", segments, colors=(0, 255, 0))
        server.flush()

        probe.wait_for(lambda s: {"/box", "/bm", "/lab", "/lines"} <= s.nodes.keys(), 5.0)
        nodes = probe.nodes
        assert nodes["/box"]["type"] == "BoxMessage"
        bm = nodes["/bm"]
        assert bm["type"] == "BatchedMeshesMessage"
        assert bm["props"]["batched_positions"].shape == (n, 3)
        np.testing.assert_array_equal(bm["props"]["batched_positions"], positions)
        np.testing.assert_array_equal(bm["props"]["batched_wxyzs"], wxyzs)
        np.testing.assert_array_equal(bm["props"]["vertices"], vertices)
        np.testing.assert_array_equal(bm["props"]["faces"], faces)
        assert bm["props"]["faces"].dtype == np.uint32
        assert nodes["/lab"]["type"] == "LabelMessage"
        assert nodes["/lab"]["props"]["text"] == "hello probe"
        assert nodes["/lab"]["position"] == (0.0, 0.0, 1.5)
        assert nodes["/lines"]["type"] == "LineSegmentsMessage"
        np.testing.assert_array_equal(nodes["/lines"]["props"]["points"], segments)
        assert nodes["/lines"]["props"]["points"].shape == (5, 2, 3)

        for k in range(5):
            new_positions = rng.uniform(-5, 5, size=(n, 3)).astype(np.float32)
            batched.batched_positions = new_positions
            box.position = (float(k), 0.5 * k, -1.0)
            server.flush()

            def changed(s: ProbeState, expected: np.ndarray = new_positions, k: int = k) -> bool:
                return np.array_equal(s.nodes["/bm"]["props"]["batched_positions"], expected) and s.nodes[
                    "/box"
                ]["position"] == (float(k), 0.5 * k, -1.0)

            probe.wait_for(changed, 5.0, description=f"update {k} of /bm and /box")
            assert probe.nodes["/bm"]["props"]["batched_positions"].shape == (n, 3)

        updates = probe.of_type("SceneNodeUpdateMessage")
        assert updates and all(u["name"] == "/bm" for u in updates)
        assert isinstance(updates[-1]["updates"]["batched_positions"], np.ndarray)

        box.wxyz = (0.0, 0.0, 0.0, 1.0)
        box.visible = False
        server.flush()
        probe.wait_for(lambda s: not s.nodes["/box"]["visible"] and s.nodes["/box"]["wxyz"] == (0, 0, 0, 1))
        assert probe.nodes["/box"]["visible"] is False

        label.remove()
        server.flush()
        probe.wait_for(lambda s: "/lab" not in s.nodes, 5.0, description="/lab removed")
        assert "/lab" in probe.removed
        assert {"/box", "/bm", "/lines"} <= probe.nodes.keys()
        assert probe.of_type("RemoveSceneNodeMessage")[-1]["name"] == "/lab"


def test_per_client_content_reaches_only_that_client(server: viser.ViserServer) -> None:
    handles: dict[int, viser.ClientHandle] = {}
    lock = threading.Lock()

    @server.on_client_connect
    def _(client: viser.ClientHandle) -> None:
        with lock:
            handles[client.client_id] = client

    server.scene.add_box("/box", color=(255, 0, 0))
    url = ws_url(server)
    with (
        open_probe(url, initial_camera=CameraSpec(position=(10.0, 0.0, 0.0))) as probe_a,
        open_probe(url, initial_camera=CameraSpec(position=(0.0, 10.0, 0.0))) as probe_b,
    ):
        poll(lambda: len(handles) == 2, 5.0, "both probes to register as clients")
        by_x = sorted(handles.values(), key=lambda h: -h.camera.position[0])
        client_a, client_b = by_x
        assert np.allclose(client_a.camera.position, (10.0, 0.0, 0.0))
        owner_a, owner_b = str(client_a.client_id), str(client_b.client_id)

        client_a.scene.add_icosphere("/only_a", radius=0.5, position=(4.0, 4.0, 0.0))
        a_box = client_a.scene.add_box("/box", color=(0, 0, 255))  # shadows the server's /box for A only
        client_a.gui.add_markdown("secret-a markdown")
        client_a.scene.add_box("/anchor/kid", position=(0.0, 1.0, 0.0))  # creates a virtual /anchor for A
        client_a.flush()
        server.scene.add_frame("/anchor", position=(1.0, 0.0, 0.0))
        server.scene.add_frame("/marker")
        server.flush()

        def a_sees_its_nodes(s: ProbeState) -> bool:
            box_owner = s.nodes["/box"]["owner"]
            return {"/only_a", "/anchor/kid", "/marker"} <= s.nodes.keys() and box_owner == owner_a

        probe_a.wait_for(a_sees_its_nodes, 5.0)
        probe_a.wait_for(
            lambda s: any(g["props"].get("_markdown") == "secret-a markdown" for g in s.gui.values()),
            5.0,
            description="A's markdown",
        )
        assert probe_a.gui and all(g["type"] == "GuiMarkdownMessage" for g in probe_a.gui.values())
        assert probe_a.nodes["/only_a"]["owner"] == owner_a
        assert probe_a.nodes["/only_a"]["position"] == (4.0, 4.0, 0.0)
        assert probe_a.nodes["/box"]["props"]["color"] == [0, 0, 255]
        assert {("", "/box"), (owner_a, "/box")} <= probe_a.variants.keys()
        # Display rule: the server's real /anchor beats A's virtual anchor; A's kid hangs below it.
        assert probe_a.variants[(owner_a, "/anchor")]["virtual"] is True
        assert probe_a.nodes["/anchor"]["owner"] == "" and probe_a.nodes["/anchor"]["virtual"] is False
        np.testing.assert_allclose(probe_a.state.scene.world_transform("/anchor/kid")[1], (1.0, 1.0, 0.0))

        probe_b.wait_for(lambda s: "/marker" in s.nodes, 5.0, description="the broadcast marker")
        assert "/only_a" not in probe_b.nodes
        assert probe_b.nodes["/box"]["owner"] == ""
        assert probe_b.nodes["/box"]["props"]["color"] == [255, 0, 0]
        assert probe_b.find_strings(["only_a", "secret-a"]) == []
        assert {m.get("owner") for m in probe_b.messages} <= {None, "", owner_b}
        assert probe_b.gui == {}
        assert probe_a.find_strings(["secret-a"])

        # Removing A's variant brings the server's /box back for A.
        a_box.remove()
        client_a.flush()
        probe_a.wait_for(lambda s: s.nodes["/box"]["owner"] == "", 5.0, description="A's /box removed")
        assert probe_a.nodes["/box"]["props"]["color"] == [255, 0, 0]


def _live_unregistered_handle(server: viser.ViserServer) -> viser.ClientHandle:
    live = server._websock_server._client_state_from_id.keys()
    found = [
        o
        for o in gc.get_objects()
        if isinstance(o, viser.ClientHandle) and o._viser_server is server and o.client_id in live
    ]
    assert len(found) == 1, found
    return found[0]


def test_camera_report_registers_the_client(server: viser.ViserServer) -> None:
    with open_probe(ws_url(server), initial_camera=None) as probe:
        probe.wait_for(lambda s: s.replay_done, 5.0)
        # Without a camera report the scene still arrives, but viser has not registered a client...
        assert server.get_clients() == {}
        # ...although a ClientHandle exists internally, and its camera getters fail (bare asserts).
        hidden = _live_unregistered_handle(server)
        with pytest.raises(AssertionError):
            _ = hidden.camera.position
        with pytest.raises(AssertionError):
            _ = hidden.camera.fov

        sent = probe.send_camera((1.0, 2.0, 3.0), (0.0, 0.0, 0.5), (0.0, 0.0, 1.0), 0.9, 1.5)
        assert sent["image_width"] == 1080 and sent["image_height"] == 720
        clients = poll(lambda: server.get_clients(), 5.0, "the client to register after its camera report")
        (client,) = clients.values()
        assert client is hidden
        cam = client.camera
        np.testing.assert_allclose(cam.position, (1.0, 2.0, 3.0))
        np.testing.assert_allclose(cam.look_at, (0.0, 0.0, 0.5))
        np.testing.assert_allclose(cam.up_direction, (0.0, 0.0, 1.0))
        assert cam.fov == pytest.approx(0.9)
        assert cam.aspect == pytest.approx(1.5)
        rot = viser.transforms.SO3(np.asarray(cam.wxyz)).as_matrix()
        forward = np.array([0.0, 0.0, 0.5]) - np.array([1.0, 2.0, 3.0])
        np.testing.assert_allclose(rot[:, 2], forward / np.linalg.norm(forward), atol=1e-9)  # +Z forward
        assert abs(rot[:, 1] @ rot[:, 2]) < 1e-9 and -rot[:, 1] @ np.array([0.0, 0.0, 1.0]) > 0  # -Y up

        # The CameraHandle setters: position moves look_at along with it.
        cam.position = (5.0, 5.0, 5.0)
        client.flush()
        probe.wait_for(lambda s: s.camera.get("position") == [5.0, 5.0, 5.0] and "look_at" in s.camera, 5.0)
        np.testing.assert_allclose(probe.camera["look_at"], (4.0, 3.0, 2.5))

        # Or queue the camera messages on the client's connection directly.
        conn = client._websock_connection
        conn.queue_message(viser_messages.SetCameraLookAtMessage(look_at=(0.0, 0.0, 0.0)))
        conn.queue_message(viser_messages.SetCameraUpDirectionMessage(position=(0.0, 1.0, 0.0)))
        conn.queue_message(viser_messages.SetCameraFovMessage(fov=0.5))
        client.flush()
        probe.wait_for(lambda s: s.camera.get("fov") == 0.5 and s.camera.get("up_direction") == [0, 1, 0])
        assert probe.camera["look_at"] == [0.0, 0.0, 0.0]


@pytest.mark.parametrize("subprotocol", ["viser-v0.0.0", "foo", ""])
def test_wrong_or_missing_subprotocol_is_refused(server: viser.ViserServer, subprotocol: str) -> None:
    # The handshake succeeds; the server then closes with 1002 before sending anything.
    with open_probe(ws_url(server), subprotocol=subprotocol) as probe:
        state = probe.wait_closed(5.0)
    assert state.close_code == 1002
    version = subprotocol.removeprefix("viser-v") if subprotocol.startswith("viser-v") else "unknown"
    assert state.close_reason == f"Version mismatch. Client: {version}, Server: {viser.__version__}"
    assert state.messages == [] and state.raw_bytes == 0
    assert server.get_clients() == {}


def test_origin_headers_and_path_are_not_checked(server: viser.ViserServer) -> None:
    url = ws_url(server) + "/ws/viser/some-id"  # viser serves its websocket on any path
    state = probe_scene(url, origin="http://evil.example", extra_headers={"X-Probe": "1"})
    assert state.replay_done and "/WorldAxes" in state.nodes
    assert state.close_code == 1000  # closed by the probe on exit, not refused


def test_wait_for_timeout_is_descriptive(server: viser.ViserServer) -> None:
    server.scene.add_box("/box")

    async def run() -> None:
        async with ViserProbe.connect(ws_url(server)) as probe:
            await probe.wait_for(lambda s: "/box" in s.nodes, 5.0)
            t0 = time.monotonic()
            with pytest.raises(TimeoutError) as info:
                await probe.wait_for(lambda s: s.nodes["/never"], 0.3, description="node /never")
            assert 0.25 < time.monotonic() - t0 < 3.0
            text = str(info.value)
            assert "node /never" in text and "/box" in text and "KeyError" in text

    asyncio.run(run())


def test_find_strings_and_points(server: viser.ViserServer) -> None:
    server.scene.add_label("/lab", "Treasure T07 is here")
    cloud = np.array([[0.0, 0.0, 0.0], [5.0, -3.0, 0.25], [1.0, 1.0, 1.0]], np.float32)
    server.scene.add_point_cloud("/pc", cloud, colors=(255, 255, 255))
    server.scene.add_frame("/f", position=(10.0, 0.0, 0.0))
    server.scene.add_box("/f/child", position=(0.5, 0.0, 0.0))

    state = probe_scene(ws_url(server), until=lambda s: "/f/child" in s.nodes)

    hits = state.find_strings(["treasure", "t07"])
    assert {(h.message_type, h.path, h.needle) for h in hits} == {
        ("LabelMessage", ".props.text", "treasure"),
        ("LabelMessage", ".props.text", "t07"),
    }
    assert state.find_strings(["TREASURE"], case_sensitive=True) == []
    assert state.find_strings(["no-such-string"]) == []

    assert state.nodes["/pc"]["props"]["points"].dtype == np.float16  # viser's default precision
    near = state.find_points_near((5.0, -3.0), 0.05, world=False)
    assert [(h.message_type, h.path, h.count) for h in near] == [("PointCloudMessage", ".props.points", 1)]
    assert state.find_points_near((-50.0, -50.0), 1.0) == []

    # /f/child sits at (0.5, 0, 0) in /f's frame, i.e. (10.5, 0, 0) in the world.
    assert state.find_points_near((10.5, 0.0), 0.01, world=False) == []
    world = state.find_points_near((10.5, 0.0), 0.01)
    assert world and all(h.space == "world" and h.node == "/f/child" for h in world)
    rot, t = state.scene.world_transform("/f/child")
    np.testing.assert_allclose(t, (10.5, 0.0, 0.0))
    np.testing.assert_allclose(rot, np.eye(3))


def test_decode_frame_rejects_garbage() -> None:
    with pytest.raises(ProbeDecodeError):
        decode_frame(b"short")
    with pytest.raises(ProbeDecodeError):
        decode_frame((10).to_bytes(8, "little") + (999).to_bytes(8, "little") + b"x" * 20)
