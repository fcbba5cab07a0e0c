"""The viser relay: the browser's viser client talks to `/ws/viser/{scene_id}`, never to viser's port.

| step | what |
|---|---|
| check | the Origin is this app's (`origin.same_origin`), else the handshake is refused (HTTP 403); the |
|       | scene exists, else close 4404; |
|       | the client asks for `viser-v<version>`, else 4400 (viser would reject it anyway) |
| accept | with that subprotocol (Chrome fails the socket with 1006 if the server picks none) |
| relay | frames both ways, bytes as bytes, to `ws://127.0.0.1:<port>` of the scene's loopback viser |
|       | server (`max_size=None`: scene messages pass 1 MiB; no deflate: it doubles the relay's CPU) |
| filter | upstream, only the message types the view takes (`ClientMessages`), each re-encoded from its |
|        | checked fields, at most one per `min_interval_s` (20 ms); viser's other client messages are |
|        | dropped |
| refuse | a client frame over the view's size cap (checked before any decoding), one that is not a |
|        | viser message, or a taken type with wrong fields closes the client with 1008 and one log line |
| close | the side that closes first has its code passed on (a stopped run gives the browser 1001) |

Why an allow-list: viser acts on every client message it parses, and some reach other clients — a
`GuiFormDirtyMessage` is re-broadcast to every client of the server and kept in its replay buffer, so on
the participants' shared server one participant could make every later one download megabytes, or talk
to them. The first-person view takes only the camera report (viser counts a client as connected after
its first one; the server sets the camera itself), and so does the observer view today: its scene has no
GUI inputs, click or drag bindings, so nothing else a viser client sends means anything to it.
Decoding: a frame is at most a few hundred bytes, decoded by msgpack with every length bounded, so no
frame makes the event loop do more than that much work.

Who may open a scene is decided by `resolve(scene_id, websocket) -> port | (port, headers) | None`,
given by the app: for a watch run, knowing its 128-bit run id is enough; a participant's view needs their
session cookie, and the headers carry the hub's one-time binding nonce upstream (app.live.participants).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Awaitable, Callable, Mapping
from dataclasses import dataclass
from typing import Any

import msgpack
import viser
import websockets
from fastapi import WebSocket
from starlette.websockets import WebSocketDisconnect
from websockets.asyncio.client import connect

from app.web.origin import refuse_cross_origin

log = logging.getLogger("treasurehunt.relay")

SUBPROTOCOL = f"viser-v{viser.__version__}"
POLICY_VIOLATION = 1008  # RFC 6455: the close code for a message that violates the endpoint's policy

# Every message type viser 1.1.1's client sends (client/src): those a view does not take are dropped;
# any other type is not a viser client's, and closes the socket.
VISER_CLIENT_MESSAGES = frozenset(
    {
        "ViewerCameraMessage",
        "ScenePointerMessage",
        "SceneNodeClickMessage",
        "SceneNodeDragMessage",
        "TransformControlsUpdateMessage",
        "TransformControlsDragStartMessage",
        "TransformControlsDragEndMessage",
        "GuiUpdateMessage",
        "GuiButtonHoldMessage",
        "GuiFormSubmitMessage",
        "GuiFormDirtyMessage",
        "FileTransferStartUpload",
        "FileTransferPart",
        "CommandTriggerMessage",
        "GetRenderResponseMessage",
        "LocalStorageGetItemResponseMessage",
        "ShareUrlRequest",
        "ShareUrlDisconnect",
    }
)


class Refused(ValueError):
    """A client frame the relay will not pass: the reason goes to the log and the close frame."""


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _camera(message: Mapping[str, Any]) -> dict[str, Any]:
    """viser's `ViewerCameraMessage` (the browser's camera, reported at most every 20 ms), checked field
    by field so that viser's handler never meets a value it would choke on."""
    vectors = {"wxyz": 4, "position": 3, "look_at": 3, "up_direction": 3}
    scalars = ("fov", "near", "far")
    pixels = ("image_height", "image_width")
    fields = {"type", *vectors, *scalars, *pixels}
    if set(message) != fields:
        raise Refused(f"ViewerCameraMessage fields {sorted(set(message) ^ fields)} wrong")
    for name, n in vectors.items():
        value = message[name]
        if not (isinstance(value, list) and len(value) == n and all(_finite(v) for v in value)):
            raise Refused(f"ViewerCameraMessage.{name} is not {n} finite numbers")
    for name in scalars:
        if not _finite(message[name]):
            raise Refused(f"ViewerCameraMessage.{name} is not a finite number")
    for name in pixels:
        value = message[name]
        if not (isinstance(value, int) and not isinstance(value, bool) and 0 <= value <= 1 << 16):
            raise Refused(f"ViewerCameraMessage.{name} is not a pixel count")
    return dict(message)


@dataclass(frozen=True)
class ClientMessages:
    """What one view's viser client may send upstream: per message type the largest frame [bytes] and the
    check of its fields (which returns the message to pass on). The decoder's bounds follow from them."""

    view: str
    max_frame_bytes: Mapping[str, int]
    checks: Mapping[str, Callable[[Mapping[str, Any]], dict[str, Any]]]
    # the least time between two messages passed upstream; sooner ones are dropped (a browser reports its
    # camera at most every 20 ms: a faster client would only load the viser loop other views share)
    min_interval_s: float = 0.02
    max_str_len: int = 64  # type and field names (the longest is 34 characters)
    max_array_len: int = 4
    max_map_len: int = 16

    @property
    def frame_cap_bytes(self) -> int:
        return max(self.max_frame_bytes.values())

    def accept(self, frame: bytes) -> bytes | None:
        """The frame to send upstream, None to drop it (a viser message this view does not take), or
        `Refused` (too big, not msgpack, not a viser client's message, wrong fields)."""
        if len(frame) > self.frame_cap_bytes:
            raise Refused(f"a frame of {len(frame)} bytes (this view takes at most {self.frame_cap_bytes})")
        unpacker = msgpack.Unpacker(
            raw=False,
            use_list=True,
            strict_map_key=True,
            max_buffer_size=self.frame_cap_bytes,
            max_str_len=self.max_str_len,
            max_bin_len=0,
            max_ext_len=0,
            max_array_len=self.max_array_len,
            max_map_len=self.max_map_len,
        )
        try:
            unpacker.feed(frame)
            message = unpacker.unpack()
            trailing = unpacker.tell() != len(frame)
        except (ValueError, TypeError, msgpack.UnpackException, msgpack.OutOfData) as exc:
            raise Refused(f"not a viser message ({type(exc).__name__})") from None
        if trailing:
            raise Refused("bytes after the message")
        if not isinstance(message, dict):
            raise Refused(f"not a viser message (a msgpack {type(message).__name__}, not a map)")
        kind = message.get("type")
        if not isinstance(kind, str) or kind not in VISER_CLIENT_MESSAGES:
            raise Refused(f"not a viser client's message (type {str(kind)[:40]!r})")
        check = self.checks.get(kind)
        if check is None:
            return None
        if len(frame) > self.max_frame_bytes[kind]:
            raise Refused(f"a {kind} of {len(frame)} bytes (at most {self.max_frame_bytes[kind]})")
        return msgpack.packb(check(message), use_bin_type=True)


# A browser's camera report is ~280 bytes (16 float64s, two ints, the field names).
CAMERA_MAX_BYTES = 512

# The participant's first-person view: the server sets the camera at the avatar's eyes; the client's
# camera report is what makes viser count the client as connected (and so get its view drawn).
FIRST_PERSON_VIEW = ClientMessages(
    "first-person", {"ViewerCameraMessage": CAMERA_MAX_BYTES}, {"ViewerCameraMessage": _camera}
)
# An observer of a watch run: orbiting the camera, and its report (follow re-aims connected clients).
OBSERVER_VIEW = ClientMessages(
    "observer", {"ViewerCameraMessage": CAMERA_MAX_BYTES}, {"ViewerCameraMessage": _camera}
)


def _sendable(code: int) -> int:
    """A close code this side may send for the one upstream gave: 1005, 1006 and 1015 are only ever
    reported, never sent (RFC 6455 §7.4.1): a viser server that died (1006) is told as 1011."""
    return code if 1000 <= code < 5000 and code not in (1005, 1006, 1015) else 1011


async def _refuse(websocket: WebSocket, code: int, reason: str) -> None:
    await websocket.accept()
    await websocket.close(code=code, reason=reason)


async def relay_viser(
    websocket: WebSocket,
    scene_id: str,
    resolve: Callable[[str, WebSocket], Awaitable[int | tuple[int, dict[str, str]] | None]],
    allowed_origins: list[str],
    takes: ClientMessages,
) -> None:
    if await refuse_cross_origin(websocket, allowed_origins):
        return
    target = await resolve(scene_id, websocket)
    port, headers = target if isinstance(target, tuple) else (target, {})
    # Refusals of a same-origin client are accepted first, so that the client reads the code and reason.
    if port is None:
        await _refuse(websocket, 4404, f"no scene {scene_id!r}")
        return
    if SUBPROTOCOL not in websocket.scope.get("subprotocols", []):
        await _refuse(websocket, 4400, f"the viser client must ask for subprotocol {SUBPROTOCOL}")
        return
    try:
        upstream = await connect(
            f"ws://127.0.0.1:{port}/",
            subprotocols=[SUBPROTOCOL],
            additional_headers=headers,
            max_size=None,
            compression=None,
            open_timeout=5,
            ping_interval=None,
            proxy=None,  # viser is on loopback: never through an HTTP(S)_PROXY of the environment
        )
    except (OSError, websockets.exceptions.WebSocketException, TimeoutError):
        await websocket.close(code=1011, reason="the scene's server is not reachable")
        return
    await websocket.accept(subprotocol=SUBPROTOCOL)

    async def down() -> tuple[int, str]:
        try:
            async for message in upstream:
                if isinstance(message, bytes):
                    await websocket.send_bytes(message)
                else:
                    await websocket.send_text(message)
        except websockets.exceptions.ConnectionClosed:
            pass
        return upstream.close_code or 1000, upstream.close_reason or ""

    async def up() -> tuple[int, str]:
        passed_at = -math.inf
        while True:
            message = await websocket.receive()
            if message["type"] == "websocket.disconnect":
                return message.get("code", 1000), ""
            try:
                data = message.get("bytes")
                if data is None:  # viser's client sends binary msgpack only
                    raise Refused("a text frame")
                passed = takes.accept(data)
            except Refused as exc:
                log.warning(
                    "viser relay (%s view of %s): closed a client that sent %s", takes.view, scene_id, exc
                )
                with contextlib.suppress(RuntimeError, WebSocketDisconnect):
                    await websocket.close(code=POLICY_VIOLATION, reason=str(exc)[:120])
                return POLICY_VIOLATION, str(exc)
            if passed is not None:
                now = time.monotonic()
                if now - passed_at < takes.min_interval_s:
                    continue  # too soon after the last one: dropped (the next report carries the state)
                passed_at = now
                await upstream.send(passed)

    tasks = [asyncio.create_task(down()), asyncio.create_task(up())]
    try:
        done, pending = await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
        for task in pending:
            task.cancel()
        code, reason = (1000, "")
        with contextlib.suppress(Exception):
            code, reason = next(iter(done)).result()
        if tasks[0] in done:  # viser closed: tell the browser why
            with contextlib.suppress(RuntimeError, WebSocketDisconnect):
                await websocket.close(code=_sendable(code), reason=reason[:120])
    finally:
        for task in tasks:
            task.cancel()
        await upstream.close()
