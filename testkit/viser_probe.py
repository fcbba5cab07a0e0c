"""A headless viser client for tests and benchmarks: connect to a viser websocket (directly, or through
the app's relay at ``ws://127.0.0.1:PORT/ws/viser/<id>``) without a browser, decode every frame, and
keep a model of the scene the browser would show.

Public API
----------
``ViserProbe.connect(url, *, subprotocol=None, origin=None, extra_headers=None, initial_camera=...)``
    async context manager yielding a connected :class:`ViserProbe` (``probe.messages``, ``probe.nodes``,
    ``probe.gui``, ``probe.camera``, ``probe.raw_bytes``, ``await probe.wait_for(...)``,
    ``await probe.send_camera(...)``, ``probe.find_strings(...)``, ``probe.find_points_near(...)``).
``open_probe(url, **kw)``
    the same from synchronous code: a :class:`SyncViserProbe` whose event loop runs in a daemon thread.
``probe_scene(url, *, until=None, timeout_s=5.0, **kw) -> ProbeState``
    connect, wait for ``until`` (default: the end of the initial replay), disconnect, return the state.
``decode_frame(frame) -> DecodedFrame`` / ``encode_client_message(dict) -> bytes``
    the wire codec on its own.

Wire protocol of viser 1.1.1 (as installed here), verified against a real ``viser.ViserServer``
------------------------------------------------------------------------------------------------
* Endpoint and subprotocol: the websocket is served on the same host/port as the HTTP client, any path
  (``ws://127.0.0.1:PORT``). The server picks the first offered subprotocol that starts with
  ``viser-v`` and then compares the version after it with ``viser.__version__``: only
  ``viser-v1.1.1`` is served. A different version (``viser-v0.0.0``), a non-viser subprotocol only
  (``foo``) or no ``Sec-WebSocket-Protocol`` header at all still completes the HTTP handshake (101),
  then the server immediately closes with code 1002 and reason
  ``"Version mismatch. Client: <version or 'unknown'>, Server: 1.1.1"`` without sending a frame.
  Offering ``["foo", "viser-v1.1.1"]`` is accepted (``viser-v1.1.1`` selected). An *empty*
  Sec-WebSocket-Protocol header (websockets' ``subprotocols=[]``) is rejected with HTTP 400. The
  ``Origin`` header is not checked at all. Server-side websocket compression is off
  (``compression=None``) and the server's max incoming message size is 50 MiB.
* Server -> client: binary frames only; one frame is one *window* of up to 128 messages (the replay
  of the whole persistent scene on connect usually arrives as one frame). Layout::

      [8 B little-endian uint64] length of the decompressed msgpack payload
      [8 B little-endian uint64] length of the zstd-compressed msgpack payload (level 1)
      [N B] zstd frame -> msgpack map {"messages": [...], "timestampSec": float,
                                       "binaryBufferLengths": [int, ...]}
      then each binary buffer, zero-padded so it starts at an offset (from the frame start)
      that is a multiple of 8; the buffers themselves are NOT compressed.

  ``timestampSec`` is the server process's ``time.perf_counter()`` when the window was encoded, so with
  an in-process server ``probe_receive_t - timestampSec`` is the delivery latency.
* Messages are msgpack maps of the dataclass fields plus ``"type"`` = the Python class name
  (``BoxMessage``, ``SetPositionMessage``, ...). Tuples travel as msgpack arrays. ``bytes`` fields
  (GLB data, image data) travel inline as msgpack bin. Every numpy array, wherever it sits (props,
  ``updates`` dicts, tuples of arrays), is replaced by the placeholder
  ``{"__binary_index": i, "dtype": "<f4"}`` (numpy ``dtype.str``: ``<f2 <f4 <f8 |u1 <u2 <u4 |i1 <i2
  <i4``) and its C-contiguous bytes become binary buffer ``i``. **The shape is not transmitted** (the
  browser builds flat typed arrays): this probe decodes flat arrays and restores the conventional
  shapes from the field names (``batched_positions`` -> (N, 3), ``batched_wxyzs`` -> (N, 4),
  ``vertices``/``faces``/``points`` -> (N, 3), line-segment and arrow ``points`` -> (N, 2, 3), ...).
* Client -> server: one binary frame per message, plain msgpack of ``{"type": ..., **fields}`` (no
  header, no compression, no placeholders).
* What the client must send first: nothing is required to receive the scene -- the server replays
  its persistent broadcast buffer as soon as the socket opens, then sends a per-connection
  ``ReplayDoneMessage`` marking the end of the replay. But the browser sends a ``ViewerCameraMessage``
  ~50 ms after connecting (and again, throttled to 20 ms, whenever the view changes), and viser only
  treats a client as connected after that first camera report: ``ViserServer.on_client_connect``
  callbacks run and ``server.get_clients()`` lists the client only then. So this probe sends one by
  default (``initial_camera=DEFAULT_CAMERA``; pass ``initial_camera=None`` for a silent observer).
  ``ViewerCameraMessage`` fields: ``wxyz`` (T_world_camera rotation, OpenCV: +Z forward, -Y up),
  ``position``, ``fov`` (vertical, radians), ``near``, ``far``, ``image_height``, ``image_width``
  (aspect = width / height), ``look_at``, ``up_direction``.
* Scene nodes: ``_CreateSceneNodeMessage`` subclasses (``BoxMessage``, ``BatchedMeshesMessage``,
  ``LabelMessage``, ``LineSegmentsMessage``, ``FrameMessage``, ``MeshMessage``, ``PointCloudMessage``,
  ...) carry ``name``, ``props``, ``owner`` and ``virtual``; the pose and visibility are NOT in the
  create message but follow as ``SetPositionMessage(name, position)``,
  ``SetOrientationMessage(name, wxyz)`` (only when not the default) and
  ``SetSceneNodeVisibilityMessage(name, visible)`` (always). Prop changes (e.g.
  ``handle.batched_positions = ...``) are ``SceneNodeUpdateMessage(name, updates={prop: value},
  owner)``; removal is ``RemoveSceneNodeMessage(name, owner)``, one per same-scope descendant.
  ``owner`` is ``""`` for ``server.scene`` and ``str(client_id)`` for ``client.scene``; each name holds
  at most one variant per owner and the browser shows the best by the display rule *real client >
  real broadcast > virtual client > virtual broadcast* (``virtual`` marks auto-created ancestor
  frames). Re-creating a name in the same scope keeps the node's pose (the server re-sends the pose
  explicitly). The root ``""`` gets a ``SetOrientationMessage`` for the world-up convention.
* GUI: ``_CreateGuiComponentMessage`` subclasses (``GuiButtonMessage``, ``GuiMarkdownMessage``, ...)
  carry ``uuid``, ``container_uuid``, ``props`` (and ``value`` for inputs); ``GuiUpdateMessage(uuid,
  updates)`` changes ``value`` or props; ``GuiRemoveMessage(uuid)`` removes.
* Camera commands (server -> client): ``SetCameraPositionMessage(position)``,
  ``SetCameraLookAtMessage(look_at)``, ``SetCameraUpDirectionMessage(position)`` (sic: the up vector
  is in a field named ``position``), ``SetCameraFovMessage(fov)``, ``SetCameraNearMessage(near)``,
  ``SetCameraFarMessage(far)``, each with ``initial: bool`` (True = the server's initial-camera
  config, which URL parameters override; False = move this client's live camera).
* Per-client messages and broadcast messages travel in two independent buffers, each with its own
  producer task writing to the same socket, so their relative order is not guaranteed.
* ``server.flush()`` / ``client.flush()`` only wake the broadcast / that client's window producer so
  the pending window is sent now instead of after the 1/60 s windowing delay; they do not block and
  do not wait for delivery, and messages are sent without them too (within a window). Superseded
  messages that have not yet been sent are culled (latest position wins), so a client may skip
  intermediate states unless the sender flushes and the test waits for each state.
* Before the first camera report the connection's ``ClientHandle`` exists inside viser but is not
  handed out (no ``on_client_connect``, not in ``get_clients()``); its ``camera`` getters are bare
  ``assert update_timestamp != 0.0`` (``AssertionError``; under ``python -O`` they would silently
  return zeros). Assigning ``camera.fov``/``near``/``far`` works and sets that timestamp, after which
  the getters return the zero-initialised pose.
* Caveat: under asyncio debug mode (``python -X dev`` / ``PYTHONASYNCIODEBUG=1``) viser 1.1.1's
  ``AsyncMessageBuffer.push`` calls ``asyncio.Event.set()`` from the calling thread and raises
  ``RuntimeError: Non-thread-safe operation`` when a producer is waiting; run these tests without it.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import copy
import dataclasses
import math
import threading
import time
from collections import Counter
from collections.abc import AsyncIterator, Callable, Iterable, Iterator, Mapping, Sequence
from typing import Any

import msgpack
import numpy as np
import viser
import viser._messages as viser_messages
import websockets.exceptions
import zstandard
from websockets.asyncio.client import ClientConnection
from websockets.asyncio.client import connect as ws_connect

__all__ = [
    "DEFAULT_CAMERA",
    "CameraSpec",
    "DecodedFrame",
    "FrameInfo",
    "PointHit",
    "ProbeClosedError",
    "ProbeDecodeError",
    "ProbeState",
    "SceneState",
    "StringHit",
    "SyncViserProbe",
    "ViserProbe",
    "camera_message",
    "decode_frame",
    "encode_client_message",
    "open_probe",
    "probe_scene",
]

VISER_SUBPROTOCOL = f"viser-v{viser.__version__}"

# Keys added by the probe to every stored message dict (not part of viser's message).
META_KEYS = ("_t", "_frame")


class ProbeDecodeError(ValueError):
    """A frame did not match viser's wire format."""


class ProbeClosedError(ConnectionError):
    """The websocket closed while something was being waited for."""


# --------------------------------------------------------------------------------------------------
# Message classification, straight from viser's own message classes.

_MESSAGE_CLASSES: dict[str, type] = {cls.__name__: cls for cls in viser_messages.Message.get_subclasses()}


def _lifecycle(type_name: str) -> tuple[str | None, str | None]:
    cls = _MESSAGE_CLASSES.get(type_name)
    if cls is None:
        return None, None
    return getattr(cls, "entity_type", None), getattr(cls, "lifecycle_phase", None)


def is_scene_message(type_name: str) -> bool:
    cls = _MESSAGE_CLASSES.get(type_name)
    return cls is not None and getattr(cls, "entity_type", None) == "scene"


# --------------------------------------------------------------------------------------------------
# Codec.

_DECOMPRESSOR = threading.local()


def _decompressor() -> zstandard.ZstdDecompressor:
    d = getattr(_DECOMPRESSOR, "d", None)
    if d is None:
        d = _DECOMPRESSOR.d = zstandard.ZstdDecompressor()
    return d


# Trailing shapes restored from field names (the wire carries dtype and byte length only).
_TRAILING_SHAPE: dict[str, tuple[int, ...]] = {
    "batched_positions": (3,),
    "batched_wxyzs": (4,),
    "vertices": (3,),
    "faces": (3,),
    "points": (3,),
    "control_points": (3,),
    "bone_positions": (3,),
    "bone_wxyzs": (4,),
    "skin_indices": (4,),
    "skin_weights": (4,),
    "normals": (3,),
}
_TYPE_TRAILING_SHAPE: dict[tuple[str, str], tuple[int, ...]] = {
    ("LineSegmentsMessage", "points"): (2, 3),
    ("LineSegmentsMessage", "colors"): (2, 3),
    ("ArrowMessage", "points"): (2, 3),
}
_COLOR_KEYS = ("colors", "batched_colors")


def restore_shape(node_type: str | None, key: str, arr: np.ndarray) -> np.ndarray:
    """Reshape a flat decoded array by viser's field-name conventions (a no-op when nothing fits)."""
    trailing = _TYPE_TRAILING_SHAPE.get((node_type or "", key)) or _TRAILING_SHAPE.get(key)
    if trailing is None and key in _COLOR_KEYS and arr.size != 3:
        trailing = (3,)
    if trailing is None:
        return arr
    n = math.prod(trailing)
    if arr.size == 0 or arr.size % n:
        return arr
    return arr.reshape(-1, *trailing)


def _replace_placeholders(obj: Any, frame: bytes, offsets: Sequence[int], lengths: Sequence[int]) -> Any:
    if isinstance(obj, dict):
        if "__binary_index" in obj and "dtype" in obj:
            idx = obj["__binary_index"]
            if not 0 <= idx < len(offsets):
                raise ProbeDecodeError(
                    f"binary placeholder index {idx} out of range ({len(offsets)} buffers)"
                )
            dtype = np.dtype(obj["dtype"])
            nbytes = lengths[idx]
            if nbytes % dtype.itemsize:
                raise ProbeDecodeError(f"buffer {idx}: {nbytes} bytes is not a multiple of {dtype}")
            return np.frombuffer(frame, dtype=dtype, count=nbytes // dtype.itemsize, offset=offsets[idx])
        return {k: _replace_placeholders(v, frame, offsets, lengths) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_replace_placeholders(v, frame, offsets, lengths) for v in obj]
    return obj


def _shape_arrays(obj: Any, node_type: str | None, key: str = "") -> Any:
    if isinstance(obj, np.ndarray):
        return restore_shape(node_type, key, obj)
    if isinstance(obj, dict):
        return {k: _shape_arrays(v, node_type, k) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_shape_arrays(v, node_type, key) for v in obj]
    return obj


@dataclasses.dataclass
class DecodedFrame:
    messages: list[dict[str, Any]]
    timestamp_sec: float
    binary_buffer_lengths: list[int]
    decompressed_size: int
    compressed_size: int
    frame_size: int


def decode_frame(frame: bytes) -> DecodedFrame:
    """Decode one server -> client frame into message dicts (numpy arrays restored, see module doc)."""
    if not isinstance(frame, (bytes, bytearray, memoryview)):
        raise ProbeDecodeError(f"expected a binary frame, got {type(frame).__name__}")
    frame = bytes(frame)
    if len(frame) < 16:
        raise ProbeDecodeError(f"frame of {len(frame)} bytes is shorter than the 16-byte header")
    decompressed_size = int.from_bytes(frame[0:8], "little")
    compressed_size = int.from_bytes(frame[8:16], "little")
    if 16 + compressed_size > len(frame):
        raise ProbeDecodeError(f"compressed size {compressed_size} exceeds the frame ({len(frame)} bytes)")
    try:
        inner = _decompressor().decompress(
            frame[16 : 16 + compressed_size], max_output_size=decompressed_size
        )
    except zstandard.ZstdError as e:
        raise ProbeDecodeError(f"zstd: {e}") from e
    if len(inner) != decompressed_size:
        raise ProbeDecodeError(f"decompressed {len(inner)} bytes, header says {decompressed_size}")
    payload = msgpack.unpackb(inner, raw=False, strict_map_key=False)
    if not isinstance(payload, dict) or "messages" not in payload:
        raise ProbeDecodeError(f"unexpected msgpack payload: {type(payload).__name__}")
    lengths = list(payload.get("binaryBufferLengths") or [])
    offsets: list[int] = []
    offset = 16 + compressed_size
    for n in lengths:
        offset += (8 - offset % 8) % 8
        offsets.append(offset)
        offset += n
    if offset > len(frame):
        raise ProbeDecodeError(f"binary buffers end at {offset}, frame has {len(frame)} bytes")
    messages = []
    for raw in payload["messages"]:
        msg = _replace_placeholders(raw, frame, offsets, lengths) if lengths else raw
        messages.append(_shape_arrays(msg, msg.get("type")) if lengths else msg)
    return DecodedFrame(
        messages=messages,
        timestamp_sec=float(payload.get("timestampSec", float("nan"))),
        binary_buffer_lengths=lengths,
        decompressed_size=decompressed_size,
        compressed_size=compressed_size,
        frame_size=len(frame),
    )


def _to_wire(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Mapping):
        return {k: _to_wire(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_to_wire(v) for v in value]
    return value


def encode_client_message(message: Mapping[str, Any]) -> bytes:
    """Encode a client -> server message the way the browser does (plain msgpack of the dict)."""
    if "type" not in message:
        raise ValueError("a viser message needs a 'type' (the Python class name)")
    return msgpack.packb(_to_wire(message), use_bin_type=True)


# --------------------------------------------------------------------------------------------------
# Camera.


@dataclasses.dataclass(frozen=True)
class CameraSpec:
    position: tuple[float, float, float] = (3.0, 3.0, 3.0)
    look_at: tuple[float, float, float] = (0.0, 0.0, 0.0)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov: float = 75.0 * math.pi / 180.0
    aspect: float = 16.0 / 9.0
    image_height: int = 720
    near: float = 0.01
    far: float = 1000.0


DEFAULT_CAMERA = CameraSpec()
# The server -> client camera commands that move a client's live view (a participant's key press).
CAMERA_TYPES = ("SetCameraPositionMessage", "SetCameraLookAtMessage")


def _look_at_wxyz(position: np.ndarray, look_at: np.ndarray, up: np.ndarray) -> tuple[float, ...]:
    """R_world_camera (OpenCV: +Z forward, +Y down, +X right) as a wxyz quaternion."""
    z = look_at - position
    if not np.linalg.norm(z) > 0:
        raise ValueError("camera look_at must differ from position")
    z = z / np.linalg.norm(z)
    up_perp = up - float(up @ z) * z
    if not np.linalg.norm(up_perp) > 1e-9:
        raise ValueError("camera up must not be parallel to the view direction")
    y = -up_perp / np.linalg.norm(up_perp)
    x = np.cross(y, z)
    return tuple(float(v) for v in viser.transforms.SO3.from_matrix(np.stack([x, y, z], axis=1)).wxyz)


def camera_message(
    position: Sequence[float],
    look_at: Sequence[float],
    up: Sequence[float] = (0.0, 0.0, 1.0),
    fov: float = DEFAULT_CAMERA.fov,
    aspect: float = DEFAULT_CAMERA.aspect,
    *,
    image_height: int = DEFAULT_CAMERA.image_height,
    near: float = DEFAULT_CAMERA.near,
    far: float = DEFAULT_CAMERA.far,
) -> dict[str, Any]:
    """The ``ViewerCameraMessage`` a browser sends for this view (fov: vertical, radians)."""
    p, t, u = (np.asarray(v, dtype=np.float64).reshape(3) for v in (position, look_at, up))
    return {
        "type": "ViewerCameraMessage",
        "wxyz": list(_look_at_wxyz(p, t, u)),
        "position": [float(v) for v in p],
        "fov": float(fov),
        "near": float(near),
        "far": float(far),
        "image_height": int(image_height),
        "image_width": round(aspect * image_height),
        "look_at": [float(v) for v in t],
        "up_direction": [float(v) for v in u],
    }


# --------------------------------------------------------------------------------------------------
# Scene model.


def _quat_matrix(wxyz: Sequence[float]) -> np.ndarray:
    w, x, y, z = (float(v) for v in wxyz)
    n = math.sqrt(w * w + x * x + y * y + z * z) or 1.0
    w, x, y, z = w / n, x / n, y / n, z / n
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _rank(node: Mapping[str, Any]) -> int:
    # viser's display rule: real client > real broadcast > virtual client > virtual broadcast.
    return (0 if node.get("virtual") else 2) + (1 if node.get("owner", "") != "" else 0)


def _strip_meta(msg: Mapping[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in msg.items() if k not in META_KEYS}


_GEOMETRY_KEYS = ("batched_positions", "points", "vertices", "control_points")


class SceneState:
    """The scene and GUI a browser would hold after applying the messages in order.

    ``variants[(owner, name)]`` holds every scope's variant; ``nodes[name]`` the effective one. A node is
    ``{"name", "type", "owner", "virtual", "props", "position", "wxyz", "visible", "created_t",
    "updated_t", "n_updates", "extra"}`` -- ``position``/``wxyz`` are the parent-relative pose (tuples),
    ``props`` the creation props with later ``SceneNodeUpdateMessage`` updates merged in (arrays shaped,
    e.g. ``props["batched_positions"]`` is (N, 3)), ``extra`` the latest other name-keyed messages
    (bindings, bone poses) by type.
    """

    def __init__(self) -> None:
        self.variants: dict[tuple[str, str], dict[str, Any]] = {}
        self.nodes: dict[str, dict[str, Any]] = {}
        self.removed: dict[str, float] = {}  # name -> time of the last removal of any variant
        self.gui: dict[str, dict[str, Any]] = {}
        self.removed_gui: dict[str, float] = {}
        self.camera: dict[str, Any] = {}  # latest live-camera commands (SetCamera*Message, initial=False)
        self.initial_camera: dict[str, Any] = {}  # same, for initial=True
        self.root_wxyz: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0)
        self.replay_done: int = 0
        self.unmatched: list[dict[str, Any]] = []  # updates for names/uuids the probe never saw created

    # -- effective variants -------------------------------------------------------------------------

    def _refresh(self, name: str) -> None:
        candidates = [v for (_, n), v in self.variants.items() if n == name]
        if not candidates:
            self.nodes.pop(name, None)
            return
        # Highest rank wins; on a tie (cannot happen across two owners) the broadcast one.
        self.nodes[name] = max(candidates, key=lambda v: (_rank(v), v["owner"] != ""))

    def _target(self, msg: Mapping[str, Any]) -> dict[str, Any] | None:
        node = self.variants.get((msg.get("owner", "") or "", msg["name"]))
        if node is None:
            self.unmatched.append(_strip_meta(msg))
        return node

    # -- applying -----------------------------------------------------------------------------------

    def apply(self, msg: Mapping[str, Any], t: float | None = None) -> str | None:
        """Apply one decoded message; returns the scene node name it touched (or None)."""
        t = time.perf_counter() if t is None else t
        mtype = msg.get("type", "")
        entity, phase = _lifecycle(mtype)
        if entity == "scene":
            return self._apply_scene(mtype, phase, msg, t)
        if entity == "gui":
            self._apply_gui(mtype, phase, msg, t)
            return None
        if mtype == "ReplayDoneMessage":
            self.replay_done += 1
        elif mtype.startswith("SetCamera") and mtype.endswith("Message"):
            fields = {k: v for k, v in _strip_meta(msg).items() if k not in ("type", "initial")}
            if mtype == "SetCameraUpDirectionMessage":
                fields = {"up_direction": fields["position"]}
            (self.initial_camera if msg.get("initial") else self.camera).update(fields)
        elif mtype == "ResetGuiMessage":
            self.gui.clear()
        elif "name" in msg and isinstance(msg.get("name"), str) and msg["name"] in self.nodes:
            # Phase-less name-keyed scene messages (click/drag bindings, ...).
            node = self.variants.get((msg.get("owner", "") or "", msg["name"]), self.nodes[msg["name"]])
            node["extra"][mtype] = _strip_meta(msg)
            return msg["name"]
        return None

    def _apply_scene(self, mtype: str, phase: str | None, msg: Mapping[str, Any], t: float) -> str | None:
        name = msg["name"]
        owner = msg.get("owner", "") or ""
        if phase == "create":
            old = self.variants.get((owner, name))
            node_type = mtype
            props = {k: _shape_arrays(v, node_type, k) for k, v in (msg.get("props") or {}).items()}
            node = {
                "name": name,
                "type": node_type,
                "owner": owner,
                "virtual": bool(msg.get("virtual", False)),
                "props": props,
                # A same-scope re-create keeps pose and visibility, as the browser does.
                "position": old["position"] if old else (0.0, 0.0, 0.0),
                "wxyz": old["wxyz"] if old else (1.0, 0.0, 0.0, 0.0),
                "visible": old["visible"] if old else True,
                "created_t": t,
                "updated_t": t,
                "n_updates": 0,
                "extra": {},
            }
            self.variants[(owner, name)] = node
            self._refresh(name)
            return name
        if phase == "remove":
            prefix = name + "/"
            doomed = [k for k in self.variants if k[0] == owner and (k[1] == name or k[1].startswith(prefix))]
            for key in doomed:
                del self.variants[key]
                self.removed[key[1]] = t
                self._refresh(key[1])
            return name
        if name == "" and mtype == "SetOrientationMessage" and ("", "") not in self.variants:
            self.root_wxyz = tuple(float(v) for v in msg["wxyz"])
            return None
        node = self._target(msg)
        if node is None:
            return None
        if mtype == "SetPositionMessage":
            node["position"] = tuple(float(v) for v in msg["position"])
        elif mtype == "SetOrientationMessage":
            node["wxyz"] = tuple(float(v) for v in msg["wxyz"])
        elif mtype == "SetSceneNodeVisibilityMessage":
            node["visible"] = bool(msg["visible"])
        elif mtype == "SceneNodeUpdateMessage":
            node["props"] = dict(node["props"])
            for k, v in (msg.get("updates") or {}).items():
                node["props"][k] = _shape_arrays(v, node["type"], k)
        else:
            node["extra"][mtype] = _strip_meta(msg)
        node["updated_t"] = t
        node["n_updates"] += 1
        return name

    def _apply_gui(self, mtype: str, phase: str | None, msg: Mapping[str, Any], t: float) -> None:
        uuid = msg.get("uuid")
        if phase == "create":
            entry = {k: v for k, v in _strip_meta(msg).items()}
            entry["props"] = dict(entry.get("props") or {})
            entry["created_t"] = entry["updated_t"] = t
            self.gui[uuid] = entry
        elif phase == "remove":
            if self.gui.pop(uuid, None) is not None:
                self.removed_gui[uuid] = t
        else:
            entry = self.gui.get(uuid)
            if entry is None:
                self.unmatched.append(_strip_meta(msg))
                return
            if mtype == "GuiUpdateMessage":
                entry["props"] = dict(entry["props"])
                for k, v in (msg.get("updates") or {}).items():
                    if k == "value":
                        entry["value"] = v
                    else:
                        entry["props"][k] = v
            else:
                entry.setdefault("extra", {})[mtype] = _strip_meta(msg)
            entry["updated_t"] = t

    # -- queries ------------------------------------------------------------------------------------

    def world_transform(self, name: str, owner: str | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(R, t) of a node in viser world coordinates, composing the effective ancestors' poses (the
        root's world-up rotation excluded). ``owner`` picks a variant for the node itself."""
        parts = [p for p in name.split("/") if p]
        lead = "/" if name.startswith("/") else ""
        chain = [lead + "/".join(parts[: i + 1]) for i in range(len(parts))]
        r = np.eye(3)
        tr = np.zeros(3)
        for i, n in enumerate(chain):
            node = self.variants.get((owner, n)) if (owner is not None and i == len(chain) - 1) else None
            node = node or self.nodes.get(n)
            if node is None:
                continue
            tr = r @ np.asarray(node["position"], dtype=np.float64) + tr
            r = r @ _quat_matrix(node["wxyz"])
        return r, tr

    def names(self) -> list[str]:
        return sorted(self.nodes)


@dataclasses.dataclass
class FrameInfo:
    index: int
    t: float  # probe's time.perf_counter() at receipt
    server_t: float  # the frame's timestampSec (server's perf_counter when encoded)
    size: int
    compressed_size: int
    decompressed_size: int
    n_messages: int
    n_buffers: int


@dataclasses.dataclass
class StringHit:
    message_index: int
    message_type: str
    path: str
    needle: str
    value: str

    def __str__(self) -> str:
        return (
            f"#{self.message_index} {self.message_type}{self.path}: {self.needle!r} in {self.value[:120]!r}"
        )


@dataclasses.dataclass
class PointHit:
    message_index: int
    message_type: str
    path: str
    space: str  # "wire" (as sent, parent-relative) or "world" (composed with the ancestors' poses)
    node: str | None
    count: int  # points of this array within the radius
    closest: tuple[float, ...]
    distance: float

    def __str__(self) -> str:
        return (
            f"#{self.message_index} {self.message_type}{self.path} [{self.space}] node={self.node}: "
            f"{self.count} point(s), closest {self.closest} at {self.distance:.4g}"
        )


# Keys whose float arrays / 3-tuples are positions; arrays under other keys in scene messages are also
# scanned (see find_points_near), these never.
_POSITION_KEYS = frozenset(
    (
        "position",
        "positions",
        "points",
        "vertices",
        "batched_positions",
        "control_points",
        "bone_positions",
        "look_at",
        "ray_origin",
        "origin",
    )
)
_NON_POSITION_KEYS = frozenset(
    (
        "wxyz",
        "batched_wxyzs",
        "bone_wxyzs",
        "batched_scales",
        "batched_opacities",
        "skin_weights",
        "colors",
        "batched_colors",
        "scale",
        "up_direction",
        "ray_direction",
        "dimensions",
        "faces",
        "skin_indices",
    )
)


def _walk(obj: Any, path: str = "") -> Iterator[tuple[str, Any]]:
    yield path, obj
    if isinstance(obj, dict):
        for k, v in obj.items():
            if path == "" and k in META_KEYS:
                continue
            yield f"{path}.{k}", k
            yield from _walk(v, f"{path}.{k}")
    elif isinstance(obj, (list, tuple)):
        for i, v in enumerate(obj):
            yield from _walk(v, f"{path}[{i}]")


def _last_key(path: str) -> str:
    tail = path.rsplit(".", 1)[-1]
    return tail.split("[", 1)[0]


def _as_points(key: str, value: Any, scene_msg: bool) -> np.ndarray | None:
    if isinstance(value, np.ndarray):
        if value.dtype.kind != "f" or value.size == 0 or value.size % 3:
            return None
        if key in _NON_POSITION_KEYS:
            return None
        if key in _POSITION_KEYS or scene_msg:
            return value.astype(np.float64).reshape(-1, 3)
        return None
    if (
        key in _POSITION_KEYS
        and isinstance(value, (list, tuple))
        and len(value) == 3
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        return np.asarray(value, dtype=np.float64).reshape(1, 3)
    return None


def _near(points: np.ndarray, center: np.ndarray, radius: float) -> tuple[int, np.ndarray, float] | None:
    d = np.linalg.norm(points[:, : center.size] - center, axis=1)
    d = np.where(np.isfinite(d), d, np.inf)
    mask = d <= radius
    if not mask.any():
        return None
    i = int(np.argmin(d))
    return int(mask.sum()), points[i], float(d[i])


class ProbeState:
    """Everything a probe received: ``messages`` (decoded dicts in arrival order, each with ``_t`` =
    ``time.perf_counter()`` at receipt and ``_frame`` = frame index), ``frames`` (:class:`FrameInfo`),
    ``raw_bytes`` (sum of frame sizes), and the :class:`SceneState` in ``scene`` (also reachable as
    ``nodes``, ``variants``, ``removed``, ``gui``, ``camera``, ``replay_done``)."""

    def __init__(self) -> None:
        self.messages: list[dict[str, Any]] = []
        self.frames: list[FrameInfo] = []
        self.raw_bytes: int = 0
        self.scene = SceneState()
        self.sent: list[dict[str, Any]] = []
        self.decode_errors: list[BaseException] = []
        self.closed: bool = False
        self.close_code: int | None = None
        self.close_reason: str | None = None

    # -- passthroughs -------------------------------------------------------------------------------

    @property
    def nodes(self) -> dict[str, dict[str, Any]]:
        return self.scene.nodes

    @property
    def variants(self) -> dict[tuple[str, str], dict[str, Any]]:
        return self.scene.variants

    @property
    def removed(self) -> dict[str, float]:
        return self.scene.removed

    @property
    def gui(self) -> dict[str, dict[str, Any]]:
        return self.scene.gui

    @property
    def camera(self) -> dict[str, Any]:
        return self.scene.camera

    @property
    def replay_done(self) -> bool:
        return self.scene.replay_done > 0

    # -- ingestion ----------------------------------------------------------------------------------

    def ingest(self, frame: bytes, t: float | None = None) -> DecodedFrame:
        t = time.perf_counter() if t is None else t
        decoded = decode_frame(frame)
        index = len(self.frames)
        self.raw_bytes += decoded.frame_size
        self.frames.append(
            FrameInfo(
                index=index,
                t=t,
                server_t=decoded.timestamp_sec,
                size=decoded.frame_size,
                compressed_size=decoded.compressed_size,
                decompressed_size=decoded.decompressed_size,
                n_messages=len(decoded.messages),
                n_buffers=len(decoded.binary_buffer_lengths),
            )
        )
        for msg in decoded.messages:
            msg["_t"] = t
            msg["_frame"] = index
            self.messages.append(msg)
            self.scene.apply(msg, t)
        return decoded

    # -- queries ------------------------------------------------------------------------------------

    def of_type(self, *types: str) -> list[dict[str, Any]]:
        return [m for m in self.messages if m.get("type") in types]

    def type_counts(self) -> Counter[str]:
        return Counter(m.get("type", "?") for m in self.messages)

    def summary(self) -> str:
        counts = ", ".join(f"{k}×{v}" for k, v in self.type_counts().most_common(12))
        nodes = sorted(self.nodes)
        shown = ", ".join(nodes[:40]) + (f", … (+{len(nodes) - 40})" if len(nodes) > 40 else "")
        removed = sorted(set(self.removed) - set(self.nodes))
        lines = [
            f"{len(self.frames)} frame(s), {self.raw_bytes} bytes, {len(self.messages)} message(s)"
            f" [{counts or 'none'}]; replay done: {self.replay_done}",
            f"nodes ({len(nodes)}): {shown or '(none)'}",
        ]
        if removed:
            lines.append(f"removed: {', '.join(removed[:40])}")
        if self.gui:
            lines.append(f"gui: {len(self.gui)} element(s)")
        if self.closed:
            lines.append(f"connection closed: code={self.close_code} reason={self.close_reason!r}")
        if self.decode_errors:
            lines.append(f"decode errors: {self.decode_errors!r}")
        return "\n".join(lines)

    def find_strings(self, needles: Iterable[str], *, case_sensitive: bool = False) -> list[StringHit]:
        """Every occurrence of any needle as a substring of any string (values and dict keys), bytes
        value or 8-bit integer array in any received message (the ``type`` name excepted)."""
        needles = [n for n in needles if n]
        folded = needles if case_sensitive else [n.lower() for n in needles]
        hits: list[StringHit] = []
        for i, msg in enumerate(self.messages):
            for path, value in _walk(msg):
                if path == ".type":
                    continue  # viser's class name, not data
                if isinstance(value, str):
                    text = value if case_sensitive else value.lower()
                elif isinstance(value, (bytes, bytearray)):
                    text = bytes(value).decode("latin-1")
                    text = text if case_sensitive else text.lower()
                elif isinstance(value, np.ndarray) and value.dtype.itemsize == 1:
                    text = value.tobytes().decode("latin-1")
                    text = text if case_sensitive else text.lower()
                else:
                    continue
                for needle, f in zip(needles, folded, strict=True):
                    if f in text:
                        shown = value if isinstance(value, str) else f"<{type(value).__name__} {len(text)} B>"
                        hits.append(StringHit(i, msg.get("type", "?"), path, needle, shown))
        return hits

    def find_points_near(
        self, xy: Sequence[float], radius_m: float, *, world: bool = True, include_unknown: bool = True
    ) -> list[PointHit]:
        """Every position-like numeric value within ``radius_m`` of ``xy`` in any received message.

        ``xy`` of length 2 compares the first two coordinates (the ground plane), of length 3 all three.
        Scanned as sent ("wire"): 3-number ``position``/``look_at``/... fields and float arrays under
        position keys (``points``, ``vertices``, ``batched_positions``, ``control_points``, ...), plus,
        with ``include_unknown``, any other float array of a scene-node message whose size is a multiple
        of 3 (orientation, scale, colour, opacity arrays are never read as points). With ``world``, the
        message log is also replayed and after each scene message the touched node and its descendants
        are checked in world coordinates: the node's origin and its geometry arrays transformed by the
        composed poses of its ancestors (node ``scale`` props and per-instance batched poses of the
        vertices are not applied). One hit per array, with the count within the radius and the closest
        point.
        """
        center = np.asarray(xy, dtype=np.float64).reshape(-1)
        if center.size not in (2, 3):
            raise ValueError("xy must have 2 or 3 coordinates")
        hits: list[PointHit] = []
        for i, msg in enumerate(self.messages):
            mtype = msg.get("type", "?")
            scene_msg = include_unknown and is_scene_message(mtype)
            for path, value in _walk(msg):
                if not path:
                    continue
                pts = _as_points(_last_key(path), value, scene_msg)
                if pts is None:
                    continue
                near = _near(pts, center, radius_m)
                if near is not None:
                    name = msg.get("name") if isinstance(msg.get("name"), str) else None
                    hits.append(
                        PointHit(i, mtype, path, "wire", name, near[0], tuple(map(float, near[1])), near[2])
                    )
        if world:
            hits.extend(self._world_hits(center, radius_m))
        return hits

    def _world_hits(self, center: np.ndarray, radius_m: float) -> list[PointHit]:
        replay = SceneState()
        hits: list[PointHit] = []
        for i, msg in enumerate(self.messages):
            touched = replay.apply(msg, msg.get("_t"))
            if touched is None or msg.get("type") == "RemoveSceneNodeMessage":
                continue
            prefix = touched.rstrip("/") + "/"
            for (owner, name), node in list(replay.variants.items()):
                if name != touched and not name.startswith(prefix):
                    continue
                r, t = replay.world_transform(name, owner)
                arrays: list[tuple[str, np.ndarray]] = [(".origin", np.zeros((1, 3)))]
                for key in _GEOMETRY_KEYS:
                    arr = node["props"].get(key)
                    if (
                        isinstance(arr, np.ndarray)
                        and arr.dtype.kind == "f"
                        and arr.size
                        and arr.size % 3 == 0
                    ):
                        arrays.append((f".props.{key}", arr.astype(np.float64).reshape(-1, 3)))
                for path, local in arrays:
                    near = _near(local @ r.T + t, center, radius_m)
                    if near is not None:
                        hits.append(
                            PointHit(
                                i,
                                msg.get("type", "?"),
                                path,
                                "world",
                                name,
                                near[0],
                                tuple(map(float, near[1])),
                                near[2],
                            )
                        )
        return hits

    def snapshot(self) -> ProbeState:
        """A copy that later messages do not change (arrays shared: they are never mutated)."""
        out = ProbeState.__new__(ProbeState)
        out.__dict__.update(self.__dict__)
        out.messages = list(self.messages)
        out.frames = list(self.frames)
        out.sent = list(self.sent)
        out.decode_errors = list(self.decode_errors)
        out.scene = copy.copy(self.scene)
        sc = out.scene
        sc.variants = {
            k: {**v, "props": dict(v["props"]), "extra": dict(v["extra"])} for k, v in sc.variants.items()
        }
        sc.nodes = {name: sc.variants[(v["owner"], name)] for name, v in self.scene.nodes.items()}
        sc.removed = dict(sc.removed)
        sc.gui = {k: {**v, "props": dict(v["props"])} for k, v in sc.gui.items()}
        sc.removed_gui = dict(sc.removed_gui)
        sc.camera = dict(sc.camera)
        sc.initial_camera = dict(sc.initial_camera)
        sc.unmatched = list(sc.unmatched)
        return out


# --------------------------------------------------------------------------------------------------
# The async probe.

Predicate = Callable[[ProbeState], Any]


def _describe(predicate: Predicate, description: str | None) -> str:
    if description:
        return description
    name = getattr(predicate, "__name__", None)
    if name and name != "<lambda>":
        return name
    return repr(predicate)


class ViserProbe:
    """A connected headless viser client. Use :meth:`connect`; attribute reads such as ``probe.nodes``,
    ``probe.messages``, ``probe.raw_bytes``, ``probe.find_strings`` are forwarded to ``probe.state``."""

    def __init__(self, ws: ClientConnection, url: str) -> None:
        self.ws = ws
        self.url = url
        self.state = ProbeState()
        self._changed = asyncio.Event()
        self._reader: asyncio.Task[None] | None = None

    def __getattr__(self, name: str) -> Any:
        # Only called for attributes not found on the probe itself.
        if name.startswith("__") or name in ("state", "ws", "url"):
            raise AttributeError(name)
        return getattr(self.state, name)

    @classmethod
    @contextlib.asynccontextmanager
    async def connect(
        cls,
        url: str,
        *,
        subprotocol: str | None = None,
        origin: str | None = None,
        extra_headers: Mapping[str, str] | None = None,
        initial_camera: CameraSpec | None = DEFAULT_CAMERA,
        open_timeout_s: float = 10.0,
        proxy: str | None = None,
    ) -> AsyncIterator[ViserProbe]:
        """Connect to ``url``. ``subprotocol`` defaults to ``viser-v<installed viser version>``; pass
        ``""`` to offer none. ``initial_camera`` is sent right after the socket opens, as the browser
        does (``None``: send nothing, so viser never registers this connection as a client). ``proxy``
        is passed to websockets (default: connect directly, ignoring proxy environment variables)."""
        if subprotocol is None:
            subprotocol = VISER_SUBPROTOCOL
        ws = await ws_connect(
            url,
            subprotocols=[subprotocol] if subprotocol else None,  # type: ignore[list-item]
            origin=origin,  # type: ignore[arg-type]
            additional_headers=dict(extra_headers) if extra_headers else None,
            max_size=None,
            open_timeout=open_timeout_s,
            proxy=proxy,
        )
        probe = cls(ws, url)
        probe._reader = asyncio.create_task(probe._read_loop())
        try:
            if initial_camera is not None:
                with contextlib.suppress(websockets.exceptions.ConnectionClosed):
                    await probe.send_camera(
                        initial_camera.position,
                        initial_camera.look_at,
                        initial_camera.up,
                        initial_camera.fov,
                        initial_camera.aspect,
                        image_height=initial_camera.image_height,
                        near=initial_camera.near,
                        far=initial_camera.far,
                    )
            yield probe
        finally:
            await probe.close()

    async def _read_loop(self) -> None:
        state = self.state
        try:
            async for frame in self.ws:
                t = time.perf_counter()
                try:
                    if isinstance(frame, str):
                        raise ProbeDecodeError(f"unexpected text frame: {frame[:200]!r}")
                    state.ingest(frame, t)
                except Exception as e:  # keep reading; wait_for reports it
                    state.decode_errors.append(e)
                self._changed.set()
        except websockets.exceptions.ConnectionClosed:
            pass
        finally:
            state.closed = True
            state.close_code = self.ws.close_code
            state.close_reason = self.ws.close_reason
            self._changed.set()

    async def close(self) -> None:
        await self.ws.close()
        if self._reader is not None:
            with contextlib.suppress(asyncio.CancelledError):
                await self._reader

    async def wait_closed(self, timeout_s: float = 5.0) -> ProbeState:
        """Wait until the server closes the connection (e.g. after a refused subprotocol)."""
        try:
            await asyncio.wait_for(asyncio.shield(self._reader), timeout_s)  # type: ignore[arg-type]
        except TimeoutError:
            raise TimeoutError(f"connection still open after {timeout_s}s\n{self.state.summary()}") from None
        return self.state

    async def send(self, message: Mapping[str, Any]) -> None:
        """Send a client -> server message dict (``{"type": "...", **fields}``)."""
        await self.ws.send(encode_client_message(message))
        self.state.sent.append({**message, "_t": time.perf_counter()})

    async def send_camera(
        self,
        position: Sequence[float],
        look_at: Sequence[float],
        up: Sequence[float] = (0.0, 0.0, 1.0),
        fov: float = DEFAULT_CAMERA.fov,
        aspect: float = DEFAULT_CAMERA.aspect,
        *,
        image_height: int = DEFAULT_CAMERA.image_height,
        near: float = DEFAULT_CAMERA.near,
        far: float = DEFAULT_CAMERA.far,
    ) -> dict[str, Any]:
        """Report a camera pose exactly as the browser does (fov: vertical, radians). Returns the message."""
        msg = camera_message(
            position, look_at, up, fov, aspect, image_height=image_height, near=near, far=far
        )
        await self.send(msg)
        return msg

    async def wait_for(
        self, predicate: Predicate, timeout_s: float = 5.0, *, description: str | None = None
    ) -> Any:
        """Re-evaluate ``predicate(state)`` after every received frame until it is truthy; return its value.

        A ``LookupError`` from the predicate counts as "not yet". Raises ``TimeoutError`` (with what was
        awaited and a summary of what arrived), :class:`ProbeClosedError` if the connection closes first,
        and :class:`ProbeDecodeError` if a frame failed to decode."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        last_error: BaseException | None = None
        while True:
            self._changed.clear()
            if self.state.decode_errors:
                raise ProbeDecodeError(f"a frame failed to decode: {self.state.decode_errors[0]!r}")
            try:
                result = predicate(self.state)
            except LookupError as e:
                result, last_error = None, e
            if _truthy(result):
                return result
            what = _describe(predicate, description)
            if self.state.closed:
                raise ProbeClosedError(f"connection closed while waiting for {what}\n{self.state.summary()}")
            remaining = deadline - loop.time()
            if remaining <= 0:
                extra = f"\nlast predicate error: {last_error!r}" if last_error is not None else ""
                raise TimeoutError(
                    f"timed out after {timeout_s}s waiting for {what}\n{self.state.summary()}{extra}"
                )
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._changed.wait(), remaining)


def _truthy(value: Any) -> bool:
    if isinstance(value, np.ndarray):
        return bool(value.size) and bool(value.all())
    return bool(value)


# --------------------------------------------------------------------------------------------------
# Synchronous use.


class SyncViserProbe:
    """A :class:`ViserProbe` driven from synchronous code: its event loop runs in a daemon thread.
    Reads (``nodes``, ``messages``, ``state``, ...) return snapshots taken on that loop, so they are
    consistent and never change under the caller; predicates of :meth:`wait_for` run on the loop."""

    def __init__(self, url: str, **connect_kwargs: Any) -> None:
        self.url = url
        self._loop = asyncio.new_event_loop()
        self._thread = threading.Thread(target=self._loop.run_forever, name="viser-probe", daemon=True)
        self._thread.start()
        self._cm = ViserProbe.connect(url, **connect_kwargs)
        try:
            self.probe: ViserProbe = self._run(self._cm.__aenter__(), timeout_s=30.0)
        except BaseException:
            self._stop_loop()
            raise
        self._closed = False

    def _run(self, coro: Any, timeout_s: float | None = None) -> Any:
        return asyncio.run_coroutine_threadsafe(coro, self._loop).result(timeout_s)

    def _call(self, fn: Callable[[], Any]) -> Any:
        async def run() -> Any:
            return fn()

        return self._run(run(), timeout_s=30.0)

    def _stop_loop(self) -> None:
        self._loop.call_soon_threadsafe(self._loop.stop)
        self._thread.join(timeout=5.0)
        if not self._thread.is_alive():
            self._loop.close()

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._run(self._cm.__aexit__(None, None, None), timeout_s=10.0)
        finally:
            self._stop_loop()

    def __enter__(self) -> SyncViserProbe:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- state --------------------------------------------------------------------------------------

    @property
    def state(self) -> ProbeState:
        return self._call(self.probe.state.snapshot)

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_") or name in ("probe", "url"):
            raise AttributeError(name)
        if callable(getattr(ProbeState, name, None)):
            # Methods (find_strings, find_points_near, of_type, summary, ...) run on the loop.
            return lambda *a, **kw: self._call(lambda: getattr(self.probe.state, name)(*a, **kw))
        return self._call(lambda: getattr(self.probe.state.snapshot(), name))

    # -- actions ------------------------------------------------------------------------------------

    def wait_for(
        self, predicate: Predicate, timeout_s: float = 5.0, *, description: str | None = None
    ) -> Any:
        return self._run(self.probe.wait_for(predicate, timeout_s, description=description), timeout_s + 10.0)

    def wait_closed(self, timeout_s: float = 5.0) -> ProbeState:
        self._run(self.probe.wait_closed(timeout_s), timeout_s + 10.0)
        return self.state

    def send(self, message: Mapping[str, Any]) -> None:
        self._run(self.probe.send(message), 10.0)

    def send_camera(self, *args: Any, **kwargs: Any) -> dict[str, Any]:
        return self._run(self.probe.send_camera(*args, **kwargs), 10.0)


def open_probe(url: str, **connect_kwargs: Any) -> SyncViserProbe:
    """``with open_probe(url) as probe: probe.wait_for(...)`` -- see :class:`SyncViserProbe`."""
    return SyncViserProbe(url, **connect_kwargs)


def _replay_done(state: ProbeState) -> bool:
    return state.replay_done


def probe_scene(
    url: str,
    *,
    until: Predicate | None = None,
    timeout_s: float = 5.0,
    description: str | None = None,
    **connect_kwargs: Any,
) -> ProbeState:
    """Connect, wait until ``until(state)`` (default: the end of the initial replay), disconnect and
    return the final :class:`ProbeState`. Usable from plain synchronous code, even inside a running
    event loop (the probe runs its own loop in a worker thread)."""
    predicate = until or _replay_done
    if until is None and description is None:
        description = "the end of the initial replay (ReplayDoneMessage)"

    async def run() -> ProbeState:
        async with ViserProbe.connect(url, **connect_kwargs) as probe:
            await probe.wait_for(predicate, timeout_s, description=description)
            return probe.state

    with concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="viser-probe") as pool:
        return pool.submit(asyncio.run, run()).result()
