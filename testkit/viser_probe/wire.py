"""The viser wire codec on its own: decode a server -> client frame, encode a client -> server message, and
tell scene messages from the rest by viser's own message classes.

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

import dataclasses
import math
import threading
from collections.abc import Mapping, Sequence
from typing import Any

import msgpack
import numpy as np
import viser
import viser._messages as viser_messages
import zstandard

VISER_SUBPROTOCOL = f"viser-v{viser.__version__}"

# Keys added by the probe to every stored message dict (not part of viser's message).
META_KEYS = ("_t", "_frame")


class ProbeDecodeError(ValueError):
    """A frame did not match viser's wire format."""


# Message classification, straight from viser's own message classes.
_MESSAGE_CLASSES: dict[str, type] = {cls.__name__: cls for cls in viser_messages.Message.get_subclasses()}


def lifecycle(type_name: str) -> tuple[str | None, str | None]:
    cls = _MESSAGE_CLASSES.get(type_name)
    if cls is None:
        return None, None
    return getattr(cls, "entity_type", None), getattr(cls, "lifecycle_phase", None)


def is_scene_message(type_name: str) -> bool:
    cls = _MESSAGE_CLASSES.get(type_name)
    return cls is not None and getattr(cls, "entity_type", None) == "scene"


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


def shape_arrays(obj: Any, node_type: str | None, key: str = "") -> Any:
    if isinstance(obj, np.ndarray):
        return restore_shape(node_type, key, obj)
    if isinstance(obj, dict):
        return {k: shape_arrays(v, node_type, k) for k, v in obj.items()}
    if isinstance(obj, list):
        return [shape_arrays(v, node_type, key) for v in obj]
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
        messages.append(shape_arrays(msg, msg.get("type")) if lengths else msg)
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
