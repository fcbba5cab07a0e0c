"""What a probe received and the scene a browser would show from it: :class:`SceneState` applies the decoded
messages in order (viser's display rule for a name's variants, poses, visibility, GUI, camera commands);
:class:`ProbeState` keeps every message and frame and searches them (strings, points near a place)."""

from __future__ import annotations

import copy
import dataclasses
import math
import time
from collections import Counter
from collections.abc import Iterable, Iterator, Mapping, Sequence
from typing import Any

import numpy as np

from testkit.viser_probe.wire import (
    META_KEYS,
    DecodedFrame,
    decode_frame,
    is_scene_message,
    lifecycle,
    shape_arrays,
)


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
        entity, phase = lifecycle(mtype)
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
            props = {k: shape_arrays(v, node_type, k) for k, v in (msg.get("props") or {}).items()}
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
                node["props"][k] = shape_arrays(v, node["type"], k)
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
