"""viser's and uvicorn's internals in one module (app/live/viser_internals.py): its checks pass on the
installed versions, a missing internal fails them with one error naming it and the versions the module was
written for, and what it does with them works on a real viser server."""

from __future__ import annotations

import contextlib
import importlib
import io
import sys
import time
import typing

import pytest
import uvicorn
import viser
import viser.infra
from viser import _assignable_props_api

from app.live import viser_internals
from app.live.viser_internals import ViserInternalsError, cache_prop_hints, check, problems
from testkit.viser_probe.client import open_probe


@pytest.fixture
def server():
    with contextlib.redirect_stdout(io.StringIO()):
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield server
    with contextlib.redirect_stdout(io.StringIO()):
        server.stop()


def test_the_installed_viser_and_uvicorn_have_every_internal_the_module_uses():
    assert viser.__version__ == viser_internals.VISER_VERSION
    assert problems() == []
    check()  # no error


def test_the_module_checks_at_import(monkeypatch):
    monkeypatch.delattr(viser.infra.WebsockServer, "on_client_connect")
    monkeypatch.delitem(sys.modules, "app.live.viser_internals")
    # a module imported anew has its own ViserInternalsError class: an ImportError all the same
    with pytest.raises(ImportError, match=r"WebsockServer\.on_client_connect\(\)"):
        importlib.import_module("app.live.viser_internals")


def _init_without(cls: type, name: str):
    """`cls.__init__` as it is, but setting `name` under another name (as a rename in viser would)."""
    original = cls.__init__

    def init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self._renamed = self.__dict__.pop(name, None)

    return init


@pytest.mark.parametrize(
    ("cls", "name"),
    [
        (viser.ViserServer, "_websock_server"),
        (viser.infra.WebsockServer, "_live_connections"),
        (viser.infra.WebsockServer, "_background_event_loop"),
        (viser.ClientHandle, "_websock_connection"),
        (uvicorn.Server, "_captured_signals"),
    ],
)
def test_an_attribute_init_no_longer_sets_is_one_error_naming_it_and_the_versions(monkeypatch, cls, name):
    monkeypatch.setattr(cls, "__init__", _init_without(cls, name))
    with pytest.raises(ViserInternalsError) as caught:
        check()
    message = str(caught.value)
    assert f"{cls.__qualname__}.{name} (set in __init__)" in message
    assert "written for viser 1.1.1 and uvicorn 0.29–0.58" in message
    assert f"installed: viser {viser.__version__}, uvicorn {uvicorn.__version__}" in message
    assert "\n" not in message
    # only what that __init__ sets is missing (WebsockServer's sets two of them)
    assert problems() and all(f"{cls.__qualname__}." in p for p in problems())


def test_a_missing_method_message_class_or_prop_hints_is_named(monkeypatch):
    monkeypatch.delattr(viser.infra._infra.WebsockMessageHandler, "queue_message")
    monkeypatch.delattr(viser._messages, "SetCameraFovMessage")
    monkeypatch.delattr(uvicorn.Server, "capture_signals")
    base = _assignable_props_api.AssignablePropsBase
    monkeypatch.setattr(base, "_prop_hints", {})  # no longer a (cached) property
    with pytest.raises(ViserInternalsError) as caught:
        check()
    message = str(caught.value)
    for name in (
        "WebsockClientConnection.queue_message()",
        "viser._messages.SetCameraFovMessage",
        "Server.capture_signals()",
        "AssignablePropsBase._prop_hints (a cached_property)",
    ):
        assert name in message
    assert message.split("not there: ", 1)[1].count("; ") == 3  # four problems, one error


def test_a_missing_replay_buffer_is_named(monkeypatch):
    for cls in (viser.infra.WebsockServer, viser.infra.WebsockMessageHandler):
        monkeypatch.delattr(cls, "get_message_buffer")
    buffer = viser.infra._async_message_buffer.AsyncMessageBuffer
    fields = {k: v for k, v in buffer.__dataclass_fields__.items() if k != "message_from_id"}
    monkeypatch.setattr(buffer, "__dataclass_fields__", fields)  # as a rename of the field would
    with pytest.raises(ViserInternalsError) as caught:
        check()
    message = str(caught.value)
    assert "WebsockServer.get_message_buffer()" in message
    assert "AsyncMessageBuffer.message_from_id (a dataclass field)" in message


def test_another_viser_version_is_named(monkeypatch):
    monkeypatch.setattr(viser, "__version__", "1.2.0")
    with pytest.raises(ViserInternalsError, match=r"viser 1\.2\.0 installed, not 1\.1\.1"):
        check()


def test_the_socket_callback_gets_the_client_id_and_the_header_before_the_client_counts(server):
    opened = []

    def on_open(client_id: int, value: str | None) -> None:
        opened.append((client_id, value, len(server.get_clients())))

    viser_internals.on_socket_open(server, "X-Test", on_open)
    probe = open_probe(f"ws://127.0.0.1:{server.get_port()}", extra_headers={"X-Test": "nonce-1"})
    try:
        deadline = time.monotonic() + 10
        while not server.get_clients():
            assert time.monotonic() < deadline, "the probe never counted as connected"
            time.sleep(0.01)
        [client_id] = server.get_clients()
        assert opened == [(client_id, "nonce-1", 0)]  # before viser counted the client
    finally:
        probe.close()


def test_the_event_loop_is_the_one_viser_sends_from(server):
    loop = viser_internals.event_loop(server)
    assert loop.is_running()
    ran = []
    loop.call_soon_threadsafe(lambda: ran.append(loop.is_running()))
    deadline = time.monotonic() + 5
    while not ran:
        assert time.monotonic() < deadline
        time.sleep(0.01)
    assert ran == [True]


def test_the_replayed_messages_are_what_the_server_broadcasts_and_not_a_clients_own(server):
    before = viser_internals.replayed_message_count(server)
    server.scene.add_icosphere("/everyone", radius=0.1)  # on server.scene: replayed to later clients
    broadcast = viser_internals.replayed_message_count(server)
    assert broadcast > before
    probe = open_probe(f"ws://127.0.0.1:{server.get_port()}")
    try:
        deadline = time.monotonic() + 10
        while not server.get_clients():
            assert time.monotonic() < deadline
            time.sleep(0.01)
        client = next(iter(server.get_clients().values()))
        client.scene.add_icosphere("/only-this-client", radius=0.1)  # that client's buffer, not the replay
        client.flush()
        probe.wait_for(lambda s: "/everyone" in s.nodes and "/only-this-client" in s.nodes, timeout_s=10)
        assert viser_internals.replayed_message_count(server) == broadcast
    finally:
        probe.close()


def test_the_camera_messages_reach_the_client(server):
    probe = open_probe(f"ws://127.0.0.1:{server.get_port()}")
    try:
        deadline = time.monotonic() + 10
        while not server.get_clients():
            assert time.monotonic() < deadline
            time.sleep(0.01)
        client = next(iter(server.get_clients().values()))
        viser_internals.queue_camera_setup(client, fov_rad=0.9, up_direction=(0.0, 0.0, 1.0))
        viser_internals.queue_camera_pose(client, (1.0, 2.0, 1.6), (2.0, 2.0, 1.5))
        client.flush()
        probe.wait_for(lambda s: "look_at" in s.camera, timeout_s=10)
        camera = probe.camera
        assert camera["fov"] == pytest.approx(0.9)
        assert list(camera["up_direction"]) == [0.0, 0.0, 1.0]
        assert list(camera["position"]) == [1.0, 2.0, 1.6]
        assert list(camera["look_at"]) == [2.0, 2.0, 1.5]
    finally:
        probe.close()


def test_the_prop_hints_are_the_classes_and_evaluated_once_per_class(server):
    cache_prop_hints()
    cache_prop_hints()  # idempotent
    a = server.scene.add_icosphere("/a", radius=0.1)
    b = server.scene.add_icosphere("/b", radius=0.2)
    assert dict(a._prop_hints) == typing.get_type_hints(type(a._impl.props))
    assert a._prop_hints is b._prop_hints  # one evaluation for the class
    b.radius = 0.3  # assignment still goes through the hints (a props update)
    assert b.radius == 0.3
    with pytest.raises(TypeError):
        a._prop_hints["radius"] = int  # read-only: no handle can change another's hints
    assert problems() == []  # the cached hints are a property: the check still holds
