"""The paper's "depth images" baseline: depth shown to the policy as extra grayscale RGB views.

The paper compares AimBot against pi0 trained with raw RGB plus the depth of each camera converted to a
grayscale RGB image (three more images, six in all). :func:`depth_to_gray` makes one such image and
:func:`add_depth_views` adds them to an observation dict.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aimbot.depth import depth_view
from aimbot.errors import fail


@dataclass(frozen=True)
class DepthImageConfig:
    """How depth becomes a grayscale view.

    Attributes:
        near_m, far_m: depths mapped to the ends of the gray ramp; depth outside is clipped to them.
        near_is_bright: near = 255, far = 0 (default); False flips the ramp.
        hole_value: gray level (0..255) of holes (no reading).
        depth_scale: metres per unit of integer depth (RealSense 0.001); float depth is metres.
        suffix: key suffix of the added views in :func:`add_depth_views`.
    """

    near_m: float = 0.1
    far_m: float = 1.5
    near_is_bright: bool = True
    hole_value: int = 0
    depth_scale: float = 0.001
    suffix: str = "_depth_image"

    def __post_init__(self) -> None:
        if not (0 <= self.near_m < self.far_m and np.isfinite(self.far_m)):
            raise fail("near_m/far_m", f"are {self.near_m}/{self.far_m}", "pass 0 <= near_m < far_m, metres")
        if not 0 <= self.hole_value <= 255:
            raise fail("hole_value", f"is {self.hole_value}", "pass a gray level in 0..255")


def depth_to_gray(depth: ArrayLike, config: DepthImageConfig = DepthImageConfig()) -> NDArray[np.uint8]:
    """A depth image as a ``(H, W, 3)`` uint8 grayscale RGB image.

    Convention:
        Metric z-depth ``(H, W)`` (float metres, or integer with ``config.depth_scale``); gray
        ``= round(255 * (far - d) / (far - near))`` for ``d`` clipped to ``[near_m, far_m]`` (flipped when
        ``near_is_bright`` is False); holes (non-finite or ``<= 0``) get ``hole_value``.
    """
    array, _ = depth_view(depth, None if np.asarray(depth).dtype.kind == "f" else config.depth_scale)
    metres = array.astype(np.float32)
    if array.dtype.kind in "iu":
        metres *= np.float32(config.depth_scale)
    holes = ~(metres > 0) | ~np.isfinite(metres)
    span = config.far_m - config.near_m
    ramp = (np.clip(metres, config.near_m, config.far_m) - config.near_m) / span
    if config.near_is_bright:
        ramp = 1.0 - ramp
    gray = np.round(255.0 * np.nan_to_num(ramp)).astype(np.uint8)
    gray[holes] = config.hole_value
    return np.repeat(gray[:, :, None], 3, axis=2)


def add_depth_views(
    obs: Mapping[str, Any], depth_keys: Mapping[str, str], config: DepthImageConfig = DepthImageConfig()
) -> dict[str, Any]:
    """A copy of ``obs`` with one grayscale depth view per image: ``obs[image_key + suffix]``.

    Args:
        obs: the observation dict.
        depth_keys: image key -> key of its depth image in ``obs``.
        config: ramp, holes and the key suffix.

    Returns:
        A new dict (``obs`` is not modified) with the added ``(H, W, 3)`` uint8 views.
    """
    out = dict(obs)
    for image_key, depth_key in depth_keys.items():
        if depth_key not in obs:
            raise fail("obs", f"has no depth {depth_key!r} for image {image_key!r}",
                       f"add the depth image under {depth_key!r} or change depth_keys")  # fmt: skip
        out[image_key + config.suffix] = depth_to_gray(obs[depth_key], config)
    return out
