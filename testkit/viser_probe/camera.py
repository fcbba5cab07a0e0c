"""The camera a headless client reports, as the browser does (``ViewerCameraMessage``), and the server's
commands that move a client's live view."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
import viser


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
