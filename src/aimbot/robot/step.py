"""The per-observation step of a live robot loop: cues on every calibrated view of one frame."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import ArrayLike

from aimbot.cues import CueInputs, CueStack, augment
from aimbot.end_effector import EndEffector
from aimbot.errors import fail
from aimbot.render import Augmented, View
from aimbot.robot.calibration import Calibration
from aimbot.robot.sensor import REALSENSE_DEPTH_SCALE
from aimbot.style import DEFAULT_STYLE, Style


def augment_robot_frame(
    calibration: Calibration,
    rgb: Mapping[str, ArrayLike],
    depth: Mapping[str, ArrayLike],
    ee: EndEffector,
    *,
    style: Style | CueStack | str = DEFAULT_STYLE,
    depth_scale: float = REALSENSE_DEPTH_SCALE,
    strict: bool = True,
    inputs: CueInputs | None = None,
) -> Augmented:
    """Shooting lines on the fixed cameras and reticles on the wrist cameras of one robot frame.

    Each named view is looked up in ``calibration``: a fixed camera keeps its pose, a wrist camera is
    placed at ``ee.world_from_ee @ ee_from_cam``. Integer (uint16) depth is read with ``depth_scale``
    where the ray is checked, so the full image is never converted.

    Convention:
        ``rgb[name]`` ``(H, W, 3)`` uint8 RGB; ``depth[name]`` ``(H, W)`` z-depth aligned to it: uint16
        counts (``depth_scale`` metres per count, RealSense 0.001) or float metres; holes are 0 / NaN.
        ``ee`` is the end-effector pose in the calibration's world frame (metres, OpenCV camera axes).

    Args:
        calibration: the cell's cameras (see :func:`aimbot.robot.load_calibration`).
        rgb: camera name -> image.
        depth: camera name -> depth image (same names as ``rgb``).
        ee: a single-frame end-effector.
        style: the cue style, or a cue stack (:mod:`aimbot.cues`: ``"default+trajectory"``) whose extra cues
            draw ``inputs``.
        depth_scale: metres per unit of integer depth (ignored for float depth).
        strict: as :func:`aimbot.augment`: when False a bad view is returned unchanged with its reason.
        inputs: the history / chunk / base pose of a stack's extra cues (:class:`aimbot.CueInputs`).

    Returns:
        :class:`aimbot.Augmented` keyed by camera name.
    """
    missing = sorted(set(rgb) - set(depth))
    if missing:
        raise fail("depth", f"has no image for views {missing}", "pass one depth image per RGB image")
    world_from_ee = ee.world_from_ee
    views = {}
    for name, image in rgb.items():
        depth_image = np.asarray(depth[name])
        scale = depth_scale if depth_image.dtype.kind in "iu" else None
        camera = calibration.camera(name, world_from_ee)
        views[name] = View(image, depth_image, camera, calibration.kind(name), scale)
    return augment(views, ee, style=style, inputs=inputs, strict=strict)
