"""The per-observation step of a live robot loop: cues on every calibrated view of one frame."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from aimbot.cues import CueInputs, CueStack, augment
from aimbot.end_effector import EndEffector
from aimbot.errors import check_real, fail
from aimbot.render import Augmented, View
from aimbot.robot.calibration import Calibration
from aimbot.style import DEFAULT_STYLE, Style


class ReportsDepthScale(Protocol):
    """A depth sensor that says its own unit, e.g. a started :class:`aimbot.robot.RealSenseCapture`."""

    @property
    def depth_scale(self) -> float:
        """Metres per depth count."""
        ...


#: Metres per count of integer depth: one number for every camera, or per camera name a number or the
#: sensor that reports it (:class:`ReportsDepthScale`); None where every depth image is float metres.
DepthScales = float | Mapping[str, "float | ReportsDepthScale"] | None


def camera_depth_scale(depth_scale: DepthScales, name: str, depth: np.ndarray) -> float | None:
    """Metres per count of camera ``name``'s depth image ``depth``: None for float depth (already metres).

    Integer depth has no default unit: a D435 counts millimetres (0.001), a D405 a tenth of one
    (0.0001), so assuming one would scale the other's depth silently by ten.

    Raises:
        InputError: integer depth without a scale for ``name``, or a scale that is not a number > 0.
    """
    if depth.dtype.kind not in "iu":
        return None
    fix = (f"pass depth_scale={{{name!r}: metres per count}} (RealSense D435: 0.001, D405: 0.0001), "
           "or the camera's started RealSenseCapture, which reports its own")  # fmt: skip
    value = depth_scale.get(name) if isinstance(depth_scale, Mapping) else depth_scale
    if value is None:
        raise fail("depth_scale", f"is missing for camera {name!r}, whose depth is {depth.dtype} counts", fix)
    return check_real(getattr(value, "depth_scale", value), f"depth_scale[{name!r}]", fix, minimum=0.0, above=True)


def augment_robot_frame(
    calibration: Calibration,
    rgb: Mapping[str, ArrayLike],
    depth: Mapping[str, ArrayLike],
    ee: EndEffector,
    *,
    style: Style | CueStack | str = DEFAULT_STYLE,
    depth_scale: DepthScales = None,
    strict: bool = True,
    inputs: CueInputs | None = None,
) -> Augmented:
    """Shooting lines on the fixed cameras and reticles on the wrist cameras of one robot frame.

    Each named view is looked up in ``calibration``: a fixed camera keeps its pose, a wrist camera is
    placed at ``ee.world_from_ee @ ee_from_cam``. Integer (uint16) depth is read with its camera's
    ``depth_scale`` where the ray is checked, so the full image is never converted.

    Convention:
        ``rgb[name]`` ``(H, W, 3)`` uint8 RGB; ``depth[name]`` ``(H, W)`` z-depth aligned to it: uint16
        counts (the camera's ``depth_scale`` metres per count) or float metres; holes are 0 / NaN.
        ``ee`` is the end-effector pose in the calibration's world frame (metres, OpenCV camera axes).

    Args:
        calibration: the cell's cameras (see :func:`aimbot.robot.load_calibration`).
        rgb: camera name -> image.
        depth: camera name -> depth image (same names as ``rgb``).
        ee: a single-frame end-effector.
        style: the cue style, or a cue stack (:mod:`aimbot.cues`: ``"default+trajectory"``) whose extra cues
            draw ``inputs``.
        depth_scale: metres per count of integer depth, for every camera or per camera name, a number or
            the sensor reporting it (:func:`camera_depth_scale`); required for integer depth, unused for
            float depth.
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
        scale = camera_depth_scale(depth_scale, name, depth_image)
        camera = calibration.camera(name, world_from_ee)
        views[name] = View(image, depth_image, camera, calibration.kind(name), scale)
    return augment(views, ee, style=style, inputs=inputs, strict=strict)
