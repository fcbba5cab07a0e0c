"""viser's and uvicorn's private internals, in one place: no other module touches them.

The app relies on a few attributes and methods that viser 1.1.1 and uvicorn 0.29–0.58 do not document.
viser is pinned (`viser==1.1.1` in pyproject.toml) and uvicorn bounded above (`<0.59`) because of them. At
import this module checks viser's version and that each of them exists on the classes (an attribute that
`__init__` sets is looked for among the names `__init__`'s code assigns; no server is started), and fails
with one `ViserInternalsError` naming what is missing and the versions this was written for. Callers use
the small functions below; tests/app/live/test_viser_internals.py holds the checks.

What the app needs, the internal it uses, and the function here that uses it:

- who a viser connection is (the relay's one-time binding nonce, a header of the websocket upgrade), read
  when the socket opens, before the client's first message: `ViserServer._websock_server` (a
  `viser.infra.WebsockServer`), its `on_client_connect` callbacks and `_live_connections[client_id]`
  (websockets' `ServerConnection`: `.request.headers`). `on_socket_open`.
- the participants' frames as callbacks on viser's own event loop, the thread that serialises and
  compresses what they queue: `WebsockServer._background_event_loop`. `event_loop`.
- the camera set without `client.camera`'s setters (~35 ms p99 at 20 participants, against ~7 ms for the
  same messages queued on the client's connection): `ClientHandle._websock_connection.queue_message` and
  `viser._messages.SetCamera*Message`. `queue_camera_setup`, `queue_camera_pose`.
- scene nodes created without a `typing.get_type_hints` each (~0.9 ms, half of what creating a node
  costs): `AssignablePropsBase._prop_hints` (a `cached_property` per handle over `self._impl.props`).
  `cache_prop_hints`.
- how many messages a viser server keeps to replay to every client that connects later (what one
  participant's socket must never add to): `WebsockServer.get_message_buffer()` (its broadcast buffer, a
  `viser.infra._async_message_buffer.AsyncMessageBuffer`) and the buffer's `message_from_id`.
  `replayed_message_count`.
- `treasurehunt serve` exiting 0 after a graceful SIGINT/SIGTERM (uvicorn re-raises the signal after its
  shutdown): `uvicorn.Server.capture_signals` and `Server._captured_signals`. `ExitZeroServer`.
"""

from __future__ import annotations

import asyncio
import contextlib
import dataclasses
import functools
import types
import typing
from collections.abc import Callable, Iterator, Sequence

import uvicorn
import viser
import viser.infra
from viser import _assignable_props_api, _messages
from viser.infra import _async_message_buffer

VISER_VERSION = "1.1.1"
UVICORN_VERSIONS = "0.29–0.58"
WRITTEN_FOR = f"viser {VISER_VERSION} and uvicorn {UVICORN_VERSIONS}"
CAMERA_MESSAGES = (
    "SetCameraPositionMessage",
    "SetCameraLookAtMessage",
    "SetCameraUpDirectionMessage",
    "SetCameraFovMessage",
)


class ViserInternalsError(ImportError):
    """An internal of viser or uvicorn that app.live.viser_internals relies on is not there."""


def _assigned_in_init(cls: type, name: str) -> bool:
    # an attribute set in __init__ is not on the class: its name is among those __init__'s code uses
    init = getattr(cls, "__init__", None)
    code = getattr(init, "__code__", None)
    return code is not None and name in code.co_names


def problems() -> list[str]:
    """What is missing of the internals this module uses (empty when all are there)."""
    missing = []
    if viser.__version__ != VISER_VERSION:
        missing.append(f"viser {viser.__version__} installed, not {VISER_VERSION}")
    websock = viser.infra.WebsockServer
    for cls, name in (
        (viser.ViserServer, "_websock_server"),
        (websock, "_live_connections"),
        (websock, "_background_event_loop"),
        (viser.ClientHandle, "_websock_connection"),
        (uvicorn.Server, "_captured_signals"),
    ):
        if not _assigned_in_init(cls, name):
            missing.append(f"{cls.__module__}.{cls.__qualname__}.{name} (set in __init__)")
    for cls, name in (
        (websock, "on_client_connect"),
        (websock, "get_message_buffer"),
        (viser.infra.WebsockClientConnection, "queue_message"),
        (uvicorn.Server, "capture_signals"),
    ):
        if not callable(getattr(cls, name, None)):
            missing.append(f"{cls.__module__}.{cls.__qualname__}.{name}()")
    buffer = _async_message_buffer.AsyncMessageBuffer
    if "message_from_id" not in {f.name for f in dataclasses.fields(buffer)}:
        missing.append(f"{buffer.__module__}.{buffer.__qualname__}.message_from_id (a dataclass field)")
    for name in CAMERA_MESSAGES:
        if not isinstance(getattr(_messages, name, None), type):
            missing.append(f"viser._messages.{name}")
    base = _assignable_props_api.AssignablePropsBase
    if not isinstance(base.__dict__.get("_prop_hints"), functools.cached_property | property):
        missing.append("viser._assignable_props_api.AssignablePropsBase._prop_hints (a cached_property)")
    if "_impl" not in getattr(base, "__annotations__", {}):
        missing.append("viser._assignable_props_api.AssignablePropsBase._impl")
    return missing


def check() -> None:
    """Raise `ViserInternalsError` naming every missing internal (see the module docstring)."""
    missing = problems()
    if missing:
        raise ViserInternalsError(
            f"app/live/viser_internals.py was written for {WRITTEN_FOR} (installed: viser "
            f"{viser.__version__}, uvicorn {uvicorn.__version__}); not there: {'; '.join(missing)}"
        )


# -- the participants' hub ---------------------------------------------------------------------------


def on_socket_open(
    server: viser.ViserServer, header: str, callback: Callable[[int, str | None], None]
) -> None:
    """Call `callback(client_id, value of the request header or None)` when a websocket to `server`
    opens: on viser's event loop, before the client's first message (and so before
    `server.on_client_connect`), with the client id its `ClientHandle` will have."""
    websock = server._websock_server

    def opened(conn: viser.infra.WebsockClientConnection) -> None:
        connection = websock._live_connections.get(conn.client_id)
        callback(conn.client_id, connection.request.headers.get(header) if connection is not None else None)

    websock.on_client_connect(opened)


def event_loop(server: viser.ViserServer) -> asyncio.AbstractEventLoop:
    """The asyncio loop of viser's server thread (where it serialises, compresses and sends)."""
    loop = server._websock_server._background_event_loop
    if loop is None:
        raise RuntimeError("the viser server has no event loop yet (it is not started)")
    return loop


def replayed_message_count(server: viser.ViserServer) -> int:
    """How many messages `server` keeps to send to every client that connects later (its broadcast
    buffer's persistent messages, after viser culled the redundant ones)."""
    return len(server._websock_server.get_message_buffer().message_from_id)


def queue_camera_setup(
    client: viser.ClientHandle, *, fov_rad: float, up_direction: tuple[float, float, float]
) -> None:
    """Queue the client's camera field of view, then its up direction (as `client.camera`'s setters send
    them, without their cost)."""
    connection = client._websock_connection
    connection.queue_message(_messages.SetCameraFovMessage(fov_rad))
    connection.queue_message(_messages.SetCameraUpDirectionMessage(up_direction))


def queue_camera_pose(
    client: viser.ClientHandle, position: Sequence[float], look_at: Sequence[float]
) -> None:
    """Queue the client's camera position, then its look-at point, in one atomic block (one wake-up of
    viser's loop for both: each is a system call)."""
    connection = client._websock_connection
    with client.atomic():
        connection.queue_message(_messages.SetCameraPositionMessage(tuple(position)))
        connection.queue_message(_messages.SetCameraLookAtMessage(tuple(look_at)))


def cache_prop_hints() -> None:
    """Make viser's scene handles read their props' type hints from a cache per props class.

    viser 1.1.1 evaluates `typing.get_type_hints` of the props class once per handle (a `cached_property`
    on each new handle): ~0.9 ms, half of what creating a scene node costs, paid for every node of every
    target that comes into a participant's view. The hints of a class do not change, so one evaluation
    per class gives the same dict (read-only here; viser only looks names up in it). For the whole
    process, idempotent."""
    base = _assignable_props_api.AssignablePropsBase
    if getattr(base, "_treasurehunt_hints_cached", False):
        return

    @functools.cache
    def hints(cls: type) -> types.MappingProxyType:
        return types.MappingProxyType(typing.get_type_hints(cls))

    base._prop_hints = property(lambda self: hints(type(self._impl.props)))
    base._treasurehunt_hints_cached = True


# -- uvicorn -----------------------------------------------------------------------------------------


class ExitZeroServer(uvicorn.Server):
    """uvicorn's server, but a SIGINT or SIGTERM that shut it down gracefully ends with exit status 0
    (uvicorn re-raises the captured signals after the shutdown, which would report the process as
    killed)."""

    @contextlib.contextmanager
    def capture_signals(self) -> Iterator[None]:
        with super().capture_signals():
            yield
            self._captured_signals.clear()


check()
