"""Reading cameras, end-effector poses and images from files (JSON, PNG, NPY)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from aimbot.camera import Camera
from aimbot.end_effector import EndEffector
from aimbot.errors import fail

CAMERA_POSE_KEYS = ("cam_from_world", "world_from_cam", "pose6")
EE_ROTATION_KEYS = ("quat", "matrix", "rotation", "euler", "axis_angle")


def _load_json(source: str | Path | Mapping[str, Any], what: str) -> Mapping[str, Any]:
    if isinstance(source, Mapping):
        return source
    try:
        data = json.loads(Path(source).read_text())
    except FileNotFoundError:
        raise fail(what, f"file {source} does not exist", "pass the path of a JSON file") from None
    except json.JSONDecodeError as error:
        raise fail(what, f"{source} is not valid JSON ({error})", "fix the file") from None
    if not isinstance(data, Mapping):
        raise fail(what, f"{source} holds a {type(data).__name__}", "write a JSON object")
    return data


def camera_from_dict(data: str | Path | Mapping[str, Any]) -> Camera:
    """A :class:`Camera` from a JSON object (or a path to one).

    Format: ``{"K": 3x3, "width": W, "height": H}`` plus exactly one pose:
    ``"cam_from_world": 4x4``, ``"world_from_cam": 4x4``, or ``"pose6": [x, y, z, a, b, c]`` of
    ``world_from_cam`` with ``"euler_axes"`` (default ``"xyz"``, SciPy naming) and ``"degrees"``.

    Convention:
        OpenCV camera axes, pixel centres at integers, metres, radians unless ``"degrees": true``.
    """
    d = _load_json(data, "camera")
    missing = [key for key in ("K", "width", "height") if key not in d]
    if missing:
        raise fail("camera", f"lacks {', '.join(missing)}", 'give "K" (3x3), "width" and "height" in pixels')
    poses = [key for key in CAMERA_POSE_KEYS if key in d]
    if len(poses) != 1:
        raise fail("camera", f"gives poses {poses or 'none'}", f"give exactly one of {', '.join(CAMERA_POSE_KEYS)}")
    width, height = int(d["width"]), int(d["height"])
    if poses[0] == "cam_from_world":
        return Camera(np.asarray(d["K"], float), np.asarray(d["cam_from_world"], float), width, height)
    if poses[0] == "world_from_cam":
        return Camera.from_world_from_cam(d["K"], d["world_from_cam"], width, height)
    return Camera.from_pose6(d["K"], d["pose6"], width, height, d.get("euler_axes", "xyz"), bool(d.get("degrees")))


def end_effector_from_dict(data: str | Path | Mapping[str, Any]) -> EndEffector:
    """An :class:`EndEffector` from a JSON object (or a path to one).

    Format: ``{"is_open": bool, "gripper_width_m": optional}`` plus either ``"matrix"``
    (4x4 ``world_from_ee``) or ``"position"`` with exactly one rotation: ``"quat"`` (with
    ``"quat_order"``, default ``"xyzw"``), ``"rotation"`` (3x3), ``"euler"`` (with ``"axes"``,
    ``"degrees"``) or ``"axis_angle"`` (radians).

    Convention:
        World frame, metres; quaternion order explicit; SciPy Euler naming.
    """
    d = _load_json(data, "ee")
    if "is_open" not in d:
        raise fail("ee", 'lacks "is_open"', 'give "is_open": true (open) or false (closed)')
    is_open, width = bool(d["is_open"]), d.get("gripper_width_m")
    rotations = [key for key in EE_ROTATION_KEYS if key in d]
    if len(rotations) != 1:
        raise fail("ee", f"gives rotations {rotations or 'none'}", f"give exactly one of {', '.join(EE_ROTATION_KEYS)}")
    kind = rotations[0]
    if kind == "matrix":
        return EndEffector.from_matrix(d["matrix"], is_open, width)
    if "position" not in d:
        raise fail("ee", 'lacks "position"', 'give "position": [x, y, z] in metres (world frame)')
    position = d["position"]
    if kind == "quat":
        return EndEffector(
            np.asarray(position, float), np.asarray(d["quat"], float), is_open, d.get("quat_order", "xyzw"), width
        )
    if kind == "rotation":
        return EndEffector.from_rotation_matrix(position, d["rotation"], is_open, width)
    if kind == "euler":
        return EndEffector.from_euler(
            position, d["euler"], is_open, d.get("axes", "xyz"), bool(d.get("degrees")), width
        )
    return EndEffector.from_axis_angle(position, d["axis_angle"], is_open, width)


def load_rgb(path: str | Path) -> np.ndarray:
    """An RGB image ``(H, W, 3)`` uint8 from a PNG/JPEG file (alpha dropped, gray expanded)."""
    from PIL import Image

    try:
        with Image.open(path) as image:
            return np.asarray(image.convert("RGB"))
    except FileNotFoundError:
        raise fail("rgb", f"file {path} does not exist", "pass the path of a PNG or JPEG image") from None


def load_depth(path: str | Path, depth_scale: float | None = None) -> tuple[np.ndarray, float | None]:
    """A depth image and its scale from ``.npy`` (float metres, or integer with a scale) or 16-bit PNG.

    Returns:
        ``(depth (H, W), depth_scale)``: a 16-bit PNG needs ``depth_scale`` (metres per unit).
    """
    p = Path(path)
    if not p.exists():
        raise fail("depth", f"file {p} does not exist", "pass a .npy (metres) or 16-bit .png depth file")
    if p.suffix == ".npy":
        depth = np.load(p)
    else:
        from PIL import Image

        with Image.open(p) as image:
            depth = np.asarray(image)
        if depth.dtype.kind not in "iu":
            raise fail("depth", f"{p} decodes to {depth.dtype}", "save depth as a 16-bit PNG or a .npy")
    if depth.dtype.kind in "iu" and depth_scale is None:
        raise fail(
            "depth_scale",
            f"is needed for integer depth in {p}",
            "pass --depth-scale in metres per unit (RealSense: 0.001)",
        )
    return depth, depth_scale


def save_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an RGB ``(H, W, 3)`` uint8 image as PNG, creating parent folders; returns the path."""
    from PIL import Image

    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(image).save(out)
    return out
