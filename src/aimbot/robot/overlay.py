"""A calibration check picture: the end-effector's axes and a world-frame grid drawn onto a camera frame.

If the calibration (and the end-effector pose) are right, the drawn axes sit on the gripper with the
blue (z, pointing) axis along the fingers, and the grid lines lie flat on the table; a wrong
intrinsic, a transposed or inverted pose or a wrong Euler order shows at a glance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aimbot.camera import Camera
from aimbot.draw import check_rgb, draw_circle, draw_disc, draw_line
from aimbot.errors import fail
from aimbot.geometry import check_rigid
from aimbot.style import BLUE, GRAY, LIGHT_GREEN, RED, YELLOW

WHITE = (255, 255, 255)


@dataclass(frozen=True)
class OverlayConfig:
    """What the calibration overlay draws.

    Attributes:
        table_z: height of the table plane in the world frame, metres (the grid lies on ``z = table_z``).
        grid_spacing_m: distance between grid lines, metres.
        grid_half_extent_m: the grid spans ``center +- half_extent`` in x and y, metres.
        grid_center_xy: grid centre in world x, y (metres); ``None`` centres it under the end-effector,
            snapped to the grid spacing so the lines stay at round world coordinates.
        axis_length_m: length of the drawn end-effector axes, metres.
        pointing_axis: the gripper's pointing direction in the end-effector frame; a thin yellow line
            continues it down to the table plane with a ring where it meets it.
        line_width_px: width of the axes; the grid is drawn half as wide.
    """

    table_z: float = 0.0
    grid_spacing_m: float = 0.1
    grid_half_extent_m: float = 0.5
    grid_center_xy: tuple[float, float] | None = None
    axis_length_m: float = 0.1
    pointing_axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    line_width_px: float = 3.0

    def __post_init__(self) -> None:
        if not (self.grid_spacing_m > 0 and self.grid_half_extent_m > 0 and self.axis_length_m > 0):
            raise fail("OverlayConfig", "has a non-positive length", "pass grid and axis lengths > 0 metres")


def _draw_polyline_world(image: np.ndarray, camera: Camera, points: np.ndarray, width: float, color) -> None:
    """Draw a world-space polyline, dropping the pieces behind the camera (they project to NaN)."""
    uv, _ = camera.project(points)
    for a, b in zip(uv[:-1], uv[1:], strict=True):
        if np.all(np.isfinite(a)) and np.all(np.isfinite(b)):
            draw_line(image, a, b, width, color)


def calibration_overlay(
    rgb: ArrayLike, camera: Camera, world_from_ee: ArrayLike, config: OverlayConfig = OverlayConfig()
) -> NDArray[np.uint8]:
    """A copy of ``rgb`` with the end-effector axes, its pointing ray and a table grid drawn on it.

    Draws: the grid on the plane ``z = table_z`` (gray, the world x axis line through the grid centre
    red-tinted, the y axis line green-tinted); the end-effector x/y/z axes in red/green/blue from its
    origin (yellow dot); the pointing ray continued to the table (thin yellow) with a ring where it meets
    the table.

    Convention:
        ``rgb`` ``(H, W, 3)`` uint8 RGB taken by ``camera``; ``world_from_ee`` ``(4, 4)`` in the same world
        frame as the camera pose (metres); OpenCV camera axes; pixel centres at integers. World lines
        are sampled every ``grid_spacing_m / 10`` so lines crossing behind the camera are clipped.
    """
    image = check_rgb(rgb).copy()
    if (image.shape[0], image.shape[1]) != (camera.height, camera.width):
        raise fail("image", f"is {image.shape[1]}x{image.shape[0]} (WxH) but the calibration says "
                   f"{camera.width}x{camera.height}",
                   "pass a frame of this camera at its calibrated resolution")  # fmt: skip
    pose = check_rigid(world_from_ee, "world_from_ee")
    origin, rotation = pose[:3, 3], pose[:3, :3]
    cfg = config
    spacing = cfg.grid_spacing_m
    if cfg.grid_center_xy is None:
        center = np.round(origin[:2] / spacing) * spacing
    else:
        center = np.asarray(cfg.grid_center_xy, dtype=np.float64)
    n = int(np.floor(cfg.grid_half_extent_m / spacing + 1e-9))
    ticks = np.arange(-n, n + 1) * spacing
    samples = np.linspace(-n * spacing, n * spacing, 20 * n + 1)
    grid_width = max(1.0, cfg.line_width_px / 2)
    for offset in ticks:
        for along_x in (True, False):
            xs = center[0] + (samples if along_x else np.full_like(samples, offset))
            ys = center[1] + (np.full_like(samples, offset) if along_x else samples)
            points = np.stack([xs, ys, np.full_like(samples, cfg.table_z)], axis=-1)
            # Highlight the lines through round world coordinates x = 0 / y = 0 when they are in view.
            line_value = center[1] + offset if along_x else center[0] + offset
            color = GRAY.as_rgb()
            if abs(line_value) < 1e-9:
                color = (220, 90, 90) if along_x else (90, 200, 90)
            _draw_polyline_world(image, camera, points, grid_width, color)
    axis = rotation @ (np.asarray(cfg.pointing_axis, dtype=np.float64) / np.linalg.norm(cfg.pointing_axis))
    if abs(axis[2]) > 1e-9:
        reach = (cfg.table_z - origin[2]) / axis[2]
        if reach > 0:
            ray = origin + np.linspace(0.0, reach, 50)[:, None] * axis
            _draw_polyline_world(image, camera, ray, 1.0, YELLOW.as_rgb())
            hit_uv, _ = camera.project(ray[-1:])
            if np.all(np.isfinite(hit_uv)):
                draw_circle(image, hit_uv[0], 3 * cfg.line_width_px, 1.5, YELLOW.as_rgb())
    for column, axis_color in zip(range(3), (RED, LIGHT_GREEN, BLUE), strict=True):
        tip = origin + cfg.axis_length_m * rotation[:, column]
        _draw_polyline_world(image, camera, np.linspace(origin, tip, 11), cfg.line_width_px, axis_color.as_rgb())
    origin_uv, _ = camera.project(origin[None])
    if np.all(np.isfinite(origin_uv)):
        draw_disc(image, origin_uv[0], cfg.line_width_px * 1.5, YELLOW.as_rgb())
        draw_circle(image, origin_uv[0], cfg.line_width_px * 1.5 + 1, 1.0, WHITE)
    return image
