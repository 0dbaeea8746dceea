"""A small synthetic table-top scene rendered analytically (RGB + exact depth).

Used by the tests, the benchmarks, the golden images and the README pictures: a textured table at
``z = 0`` and a box on it, seen by a fixed camera and by a wrist camera attached to the gripper.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from aimbot.camera import Camera, intrinsics_from_fov
from aimbot.end_effector import EndEffector
from aimbot.geometry import rigid_transform

# The wrist camera sits 12 cm behind and 5 cm beside the gripper origin, looking along +z of the gripper.
EE_FROM_WRIST_CAM = rigid_transform(
    np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]), np.array([0.05, 0.0, -0.12])
)


@dataclass(frozen=True)
class Scene:
    """A table (plane ``z = 0``) and an axis-aligned box, in metres (world frame, z up)."""

    box_min: tuple[float, float, float] = (0.02, -0.04, 0.0)
    box_max: tuple[float, float, float] = (0.10, 0.04, 0.08)

    def render(self, camera: Camera) -> tuple[NDArray[np.uint8], NDArray[np.float32]]:
        """RGB ``(H, W, 3)`` uint8 and metric z-depth ``(H, W)`` float32 (``inf`` where nothing is hit).

        Convention:
            OpenCV camera axes, pixel centres at integers; depth along the optical axis in metres.
        """
        u, v = np.meshgrid(np.arange(camera.width, dtype=float), np.arange(camera.height, dtype=float))
        k = camera.K
        rays_cam = np.stack(
            [(u - k[0, 2] - k[0, 1] * (v - k[1, 2]) / k[1, 1]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)],
            axis=-1,
        )
        world_from_cam = camera.world_from_cam
        origin = world_from_cam[:3, 3]
        rays = rays_cam @ world_from_cam[:3, :3].T  # z-component of rays_cam is 1: t is z-depth
        with np.errstate(divide="ignore", invalid="ignore"):
            t_table = np.where(rays[..., 2] < 0, -origin[2] / rays[..., 2], np.inf)
            lo = (np.array(self.box_min) - origin) / rays
            hi = (np.array(self.box_max) - origin) / rays
        t_near = np.nanmax(np.minimum(lo, hi), axis=-1)
        t_far = np.nanmin(np.maximum(lo, hi), axis=-1)
        hits_box = (t_near <= t_far) & (t_far > 0)
        t_box = np.where(hits_box, np.maximum(t_near, 0), np.inf)
        depth = np.minimum(t_table, t_box)
        point = origin + depth[..., None] * rays
        checker = ((np.floor(point[..., 0] / 0.05) + np.floor(point[..., 1] / 0.05)) % 2)[..., None]
        table = np.where(checker > 0, [150, 120, 90], [175, 145, 110])
        on_top = np.abs(point[..., 2] - self.box_max[2]) < 1e-6
        box = np.where(on_top[..., None], [235, 232, 220], [190, 186, 175])
        rgb = np.where((t_box <= t_table)[..., None], box, table)
        rgb = np.where(np.isfinite(depth)[..., None], rgb, [90, 110, 140])
        return rgb.astype(np.uint8), depth.astype(np.float32)


def fixed_camera(width: int = 256, height: int = 256) -> Camera:
    """A front camera about 0.55 m from the box, 0.38 m up, 45 degrees vertical field of view."""
    k = intrinsics_from_fov(45.0, width, height)
    return Camera.look_at(k, (0.25, -0.45, 0.38), (0.04, -0.04, 0.1), width, height)


def wrist_camera(ee: EndEffector, width: int = 256, height: int = 256) -> Camera:
    """The wrist camera of ``ee``: ``world_from_cam = world_from_ee @ EE_FROM_WRIST_CAM``, 70 deg fovy."""
    return Camera.from_world_from_cam(
        intrinsics_from_fov(70.0, width, height), ee.world_from_ee @ EE_FROM_WRIST_CAM, width, height
    )


def gripper_pose(
    position: tuple[float, float, float] = (0.06, -0.12, 0.22),
    tilt_deg: float = 35.0,
    is_open: bool = True,
    gripper_width_m: float = 0.08,
) -> EndEffector:
    """A gripper pointing down and tilted ``tilt_deg`` towards +y (the box), at ``position`` (metres)."""
    return EndEffector.from_euler(
        position, (180.0 + tilt_deg, 0.0, 0.0), is_open, axes="xyz", degrees=True, gripper_width_m=gripper_width_m
    )


def approach_history(ee: EndEffector, steps: int = 24) -> NDArray[np.float64]:
    """Past end-effector positions ``(steps, 3)`` (world, metres, oldest first) of an arc that comes down over
    the box to ``ee``'s position from 20 cm away; the current position itself is not included."""
    t = np.linspace(0.0, 1.0, steps + 1)[:-1, None]
    start = ee.position + np.array([0.16, -0.12, 0.06])
    lift = np.array([0.0, 0.0, 0.08]) * np.sin(np.pi * t)
    return start * (1 - t) + ee.position * t + lift


def approach_chunk(steps: int = 10) -> NDArray[np.float64]:
    """A chunk of ``steps`` delta actions ``(steps, 7)`` (metres; rotation columns zero, the gripper column
    -1 = open) that moves the gripper sideways (-x, slowing down) and down towards the table of :class:`Scene`."""
    chunk = np.zeros((steps, 7))
    chunk[:, 0] = -0.014 * np.linspace(1.0, 0.5, steps)
    chunk[:, 1] = 0.004
    chunk[:, 2] = -0.007
    chunk[:, 6] = -1.0
    return chunk


EXAMPLE_FILES = {"rgb": "rgb.png", "depth": "depth.npy", "camera": "camera.json", "ee": "ee.json"}


def write_example_frame(folder: str | os.PathLike[str], width: int = 256, height: int = 256) -> dict[str, Path]:
    """Write one frame of :class:`Scene` seen by :func:`fixed_camera`, with the open gripper of
    :func:`gripper_pose` above the box, as the four files ``aimbot render`` reads; returns their paths by role
    (``rgb``, ``depth``, ``camera``, ``ee``).

    Convention:
        ``rgb.png`` ``(height, width, 3)`` uint8; ``depth.npy`` ``(height, width)`` float32 metric z-depth in
        metres (``inf`` where the ray leaves the scene); ``camera.json`` ``{"K", "width", "height",
        "world_from_cam"}`` (OpenCV axes, world metres); ``ee.json`` ``{"position", "quat", "quat_order": "xyzw",
        "is_open", "gripper_width_m"}`` (world frame, metres).

    Raises:
        InputError: naming ``folder`` when it is not a folder, already holds one of the files (nothing is
        overwritten), or cannot be written.
    """
    from PIL import Image

    from aimbot.errors import fail
    from aimbot.io import writable_location, write_output

    root = writable_location(folder, "folder")
    if root.exists() and not root.is_dir():
        raise fail("folder", f"{folder} is a file", "name a new or empty folder")
    present = [name for name in EXAMPLE_FILES.values() if (root / name).exists()]
    if present:
        raise fail("folder", f"{folder} already holds {', '.join(present)}", "name a new or empty folder")
    camera = fixed_camera(width, height)
    rgb, depth = Scene().render(camera)
    opening_m = 0.08
    ee = gripper_pose(gripper_width_m=opening_m)
    camera_record = {"K": camera.K.tolist(), "width": width, "height": height,
                     "world_from_cam": camera.world_from_cam.tolist()}  # fmt: skip
    ee_record = {"position": ee.position.tolist(), "quat": ee.quat.tolist(), "quat_order": ee.quat_order,
                 "is_open": True, "gripper_width_m": opening_m}  # fmt: skip
    writers = {
        "rgb": lambda temporary: Image.fromarray(rgb).save(temporary, format="PNG"),
        "depth": lambda temporary: np.save(temporary, depth),
        "camera": lambda temporary: temporary.write_text(json.dumps(camera_record, indent=1)),
        "ee": lambda temporary: temporary.write_text(json.dumps(ee_record, indent=1)),
    }
    return {role: write_output(root / EXAMPLE_FILES[role], write, "folder") for role, write in writers.items()}
