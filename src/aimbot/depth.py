"""Depth images: validation and conversion to metres."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aimbot.errors import fail


def depth_view(
    depth: ArrayLike, depth_scale: float | None, name: str = "depth", batched: bool = False
) -> tuple[np.ndarray, float]:
    """Validate a depth image (or a stack of them) without copying it.

    Convention:
        Metric z-depth along the optical axis, metres, pixel-aligned with the RGB image; shape
        ``(H, W)`` or ``(H, W, 1)`` (``(F, H, W)`` / ``(F, H, W, 1)`` when ``batched``). Float depth is
        in metres unless ``depth_scale`` is given; integer depth (uint16 from RGB-D sensors) needs
        ``depth_scale`` in metres per unit (RealSense: 0.001). Non-finite or ``<= 0`` values are holes.

    Returns:
        The depth as a ``(H, W)`` (or ``(F, H, W)``) array view in its own dtype and the scale to
        multiply it by to get metres.

    Raises:
        InputError: wrong shape or dtype, or integer depth without ``depth_scale``.
    """
    array = np.asarray(depth)
    want = 3 if batched else 2
    if array.ndim == want + 1 and array.shape[-1] == 1:
        array = array[..., 0]
    if array.ndim != want:
        shape = "(F, H, W)" if batched else "(H, W)"
        raise fail(name, f"has shape {array.shape}", f"pass a depth image of shape {shape} (or with a trailing 1)")
    kind = array.dtype.kind
    if kind not in "fiu" or (kind == "f" and array.dtype.itemsize < 4):  # no float16
        raise fail(name, f"has dtype {array.dtype}", "pass float32/float64 metres or integer depth with depth_scale")
    if depth_scale is None:
        if kind != "f":
            raise fail(
                name,
                f"has integer dtype {array.dtype} but no depth_scale was given",
                "pass depth_scale= in metres per unit (RealSense: 0.001) or convert to metres",
            )
        return array, 1.0
    if not np.isfinite(depth_scale) or depth_scale <= 0:
        raise fail("depth_scale", f"is {depth_scale}", "pass metres per depth unit, > 0 (RealSense: 0.001)")
    return array, float(depth_scale)


def metric_depth(depth: ArrayLike, depth_scale: float | None = None) -> NDArray[np.float32]:
    """Depth in metres as float32 ``(*, H, W)``, holes (non-finite or ``<= 0``) set to NaN.

    Convention:
        ``depth_scale`` is metres per unit of integer depth (RealSense: 0.001); float depth is taken
        as metres unless a scale is given.
    """
    array = np.asarray(depth)
    if array.ndim >= 3 and array.shape[-1] == 1:
        array = array[..., 0]
    if array.dtype.kind in "iu" and depth_scale is None:
        raise fail(
            "depth",
            f"has integer dtype {array.dtype} but no depth_scale was given",
            "pass depth_scale= in metres per unit (RealSense: 0.001)",
        )
    metres = array.astype(np.float32) * np.float32(1.0 if depth_scale is None else depth_scale)
    metres[~(metres > 0) | ~np.isfinite(metres)] = np.nan
    return metres
