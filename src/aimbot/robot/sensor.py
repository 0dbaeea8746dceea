"""RGB-D sensor depth: intrinsics from the sensor, depth-to-colour alignment, light hole filling.

RealSense-style sensors deliver depth as uint16 counts (``depth_scale`` metres per count, 0.001 for
RealSense D4xx), with 0 where there is no reading, often at another resolution than colour and seen
from another optical centre. AimBot needs metric z-depth pixel-aligned with the colour image; this
module gets it there. Conversion to metres is :func:`aimbot.depth.metric_depth` (holes become NaN).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aimbot.camera import Camera
from aimbot.depth import depth_view, metric_depth
from aimbot.errors import fail
from aimbot.geometry import check_rigid, project_points, transform_points

REALSENSE_DEPTH_SCALE = 0.001
FillMode = Literal["farthest", "nearest"]


@dataclass(frozen=True)
class Intrinsics:
    """A sensor stream's pinhole intrinsics, as the sensor describes them.

    Convention:
        Pixels; ``(ppx, ppy)`` is the principal point with pixel centres at integer coordinates
        (RealSense's convention, the same as aimbot's), so ``K = [[fx, 0, ppx], [0, fy, ppy], [0, 0, 1]]``.
        ``model``/``coeffs`` record the lens distortion the sensor reports; aimbot projects with the
        pinhole ``K`` only (RealSense colour streams report zero or near-zero coefficients).

    Attributes:
        fx, fy: focal lengths in pixels.
        ppx, ppy: principal point in pixels.
        width, height: image size in pixels.
        model: distortion model name, e.g. ``"brown_conrady"``, ``"none"``.
        coeffs: the 5 distortion coefficients.
    """

    fx: float
    fy: float
    ppx: float
    ppy: float
    width: int
    height: int
    model: str = "none"
    coeffs: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        if not (self.fx > 0 and self.fy > 0):
            raise fail("intrinsics", f"has fx={self.fx}, fy={self.fy}", "focal lengths must be > 0 pixels")
        if self.width <= 0 or self.height <= 0:
            raise fail("intrinsics", f"has size {self.width}x{self.height}", "width and height must be > 0")

    @classmethod
    def from_realsense(cls, intrinsics: Any) -> Intrinsics:
        """Read a ``pyrealsense2.intrinsics`` (``stream_profile.as_video_stream_profile().intrinsics``).

        Any object with ``fx, fy, ppx, ppy, width, height`` (and optionally ``model``, ``coeffs``) works.
        """
        model = str(getattr(intrinsics, "model", "none")).rsplit(".", 1)[-1]
        coeffs = tuple(float(c) for c in getattr(intrinsics, "coeffs", (0.0,) * 5))
        return cls(
            fx=float(intrinsics.fx),
            fy=float(intrinsics.fy),
            ppx=float(intrinsics.ppx),
            ppy=float(intrinsics.ppy),
            width=int(intrinsics.width),
            height=int(intrinsics.height),
            model=model,
            coeffs=coeffs,
        )

    @classmethod
    def from_K(cls, K: ArrayLike, width: int, height: int) -> Intrinsics:
        """Intrinsics from a ``(3, 3)`` ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` and the image size."""
        k = np.asarray(K, dtype=np.float64)
        if k.shape != (3, 3):
            raise fail("K", f"has shape {k.shape}", "pass a 3x3 intrinsic matrix")
        return cls(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), int(width), int(height))

    @property
    def K(self) -> NDArray[np.float64]:  # noqa: N802 - the paper's symbol
        """The ``(3, 3)`` pinhole intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.ppx], [0.0, self.fy, self.ppy], [0.0, 0.0, 1.0]])

    def camera(self, world_from_cam: ArrayLike) -> Camera:
        """An :class:`aimbot.Camera` with these intrinsics at ``world_from_cam`` ``(4, 4)`` (OpenCV axes)."""
        return Camera.from_world_from_cam(self.K, world_from_cam, self.width, self.height)


def resize_depth_nearest(depth: ArrayLike, width: int, height: int) -> np.ndarray:
    """Nearest-neighbour resize of a depth image that is already aligned to colour (e.g. by the SDK).

    Nearest (never interpolated) so that no depth is invented between a foreground and a background.

    Convention:
        Pixel centres at integer coordinates: output pixel ``(u, v)`` takes input pixel
        ``(floor((u + 0.5) * W_in / width), floor((v + 0.5) * H_in / height))``.

    Args:
        depth: ``(H_in, W_in)`` depth of any dtype.
        width, height: output size in pixels.

    Returns:
        ``(height, width)`` array of the input dtype (the input itself when the size already matches).
    """
    array = np.asarray(depth)
    if array.ndim == 3 and array.shape[-1] == 1:
        array = array[..., 0]
    if array.ndim != 2:
        raise fail("depth", f"has shape {array.shape}", "pass an (H, W) depth image")
    h_in, w_in = array.shape
    if (h_in, w_in) == (height, width):
        return array
    cols = np.minimum(((np.arange(width) + 0.5) * (w_in / width)).astype(np.intp), w_in - 1)
    rows = np.minimum(((np.arange(height) + 0.5) * (h_in / height)).astype(np.intp), h_in - 1)
    return array[rows[:, None], cols[None, :]]


def align_depth_to_color(
    depth_m: ArrayLike,
    depth_intrinsics: Intrinsics,
    color_intrinsics: Intrinsics,
    color_from_depth: ArrayLike,
) -> NDArray[np.float32]:
    """Reproject metric depth from the depth camera into the colour camera (what ``rs.align`` does).

    Each valid depth pixel is back-projected to 3D, moved into the colour camera frame and splatted
    onto every colour pixel its footprint (the projections of its corners) covers; where several land
    on one colour pixel the nearest wins (z-buffer). Colour pixels that nothing lands on are holes.

    Convention:
        Pinhole intrinsics with pixel centres at integer coordinates (RealSense and aimbot alike);
        OpenCV camera axes; ``color_from_depth`` ``(4, 4)`` maps depth-camera points to colour-camera
        points (``pyrealsense2``: ``depth_profile.get_extrinsics_to(color_profile)``), metres.
        Input depth is metric z-depth of the depth camera; output is metric z-depth of the colour
        camera. Distortion coefficients are ignored.

    Args:
        depth_m: ``(H_d, W_d)`` float depth in metres; non-finite or ``<= 0`` are holes.
        depth_intrinsics: intrinsics of the depth stream (size must match ``depth_m``).
        color_intrinsics: intrinsics of the colour stream (sets the output size).
        color_from_depth: ``(4, 4)`` rigid transform.

    Returns:
        ``(H_c, W_c)`` float32 depth in metres, NaN where there is no reading.
    """
    depth, _ = depth_view(depth_m, None, "depth_m")
    if depth.shape != (depth_intrinsics.height, depth_intrinsics.width):
        raise fail("depth_m", f"has shape {depth.shape}",
                   f"pass the depth stream's image of {depth_intrinsics.height}x{depth_intrinsics.width} "
                   "(rows x columns) as its intrinsics say")  # fmt: skip
    transform = check_rigid(color_from_depth, "color_from_depth")
    v, u = np.nonzero(np.isfinite(depth) & (depth > 0))
    z = depth[v, u].astype(np.float64)
    w_c, h_c = color_intrinsics.width, color_intrinsics.height
    out = np.full((h_c, w_c), np.inf)
    if z.size:
        # Back-project the two opposite corners of each depth pixel's footprint.
        corners = []
        for offset in (-0.5, 0.5):
            x = (u + offset - depth_intrinsics.ppx) / depth_intrinsics.fx * z
            y = (v + offset - depth_intrinsics.ppy) / depth_intrinsics.fy * z
            points = transform_points(transform, np.stack([x, y, z], axis=-1))
            uv, z_color = project_points(color_intrinsics.K, points)
            corners.append((uv, z_color))
        (uv0, z0), (uv1, z1) = corners
        z_color = 0.5 * (z0 + z1)
        ok = (z0 > 0) & (z1 > 0)
        # Colour pixels whose centres lie inside the footprint (at least the one nearest its centre).
        lo = np.floor(np.minimum(uv0, uv1) + 0.5)
        hi = np.ceil(np.maximum(uv0, uv1) - 0.5)
        mid = np.round(0.5 * (uv0 + uv1))
        empty = lo > hi
        lo = np.where(empty, mid, lo)
        hi = np.where(empty, mid, hi)
        lo, hi, z_color = lo[ok], hi[ok], z_color[ok]
        inside = (hi[:, 0] >= 0) & (lo[:, 0] <= w_c - 1) & (hi[:, 1] >= 0) & (lo[:, 1] <= h_c - 1)
        lo, hi, z_color = lo[inside].astype(np.intp), hi[inside].astype(np.intp), z_color[inside]
        span = hi - lo
        max_span = int(span.max(initial=0))
        flat = out.reshape(-1)
        for dv in range(max_span + 1):
            for du in range(max_span + 1):
                keep = (span[:, 0] >= du) & (span[:, 1] >= dv)
                cu, cv = lo[keep, 0] + du, lo[keep, 1] + dv
                in_image = (cu >= 0) & (cu < w_c) & (cv >= 0) & (cv < h_c)
                index = cv[in_image] * w_c + cu[in_image]
                np.minimum.at(flat, index, z_color[keep][in_image])
    out[~np.isfinite(out)] = np.nan
    return out.astype(np.float32)


def fill_holes(depth_m: ArrayLike, iterations: int = 1, mode: FillMode = "farthest") -> NDArray[np.float32]:
    """Light hole filling: each pass fills every hole pixel that touches a reading.

    A hole pixel (non-finite or ``<= 0``) with at least one valid pixel among its 8 neighbours takes
    the farthest (``"farthest"``, like RealSense's ``hole_filling_filter`` mode 1, the default: it never
    invents an occluder) or the nearest (``"nearest"``) of them. ``iterations`` passes fill holes up
    to about ``2 * iterations`` pixels wide; larger holes stay holes. Vectorised, no Python loop over
    pixels.

    Args:
        depth_m: ``(H, W)`` float depth in metres.
        iterations: number of passes (0 returns a float32 copy).
        mode: ``"farthest"`` or ``"nearest"``.

    Returns:
        ``(H, W)`` float32 depth in metres, NaN where holes remain.
    """
    if mode not in ("farthest", "nearest"):
        raise fail("mode", f"is {mode!r}", 'use "farthest" or "nearest"')
    if iterations < 0:
        raise fail("iterations", f"is {iterations}", "pass 0 or more passes")
    depth, _ = depth_view(depth_m, None, "depth_m")
    out = np.array(depth, dtype=np.float32)
    out[~(out > 0) | ~np.isfinite(out)] = np.nan
    h, w = out.shape
    fill_value = -np.inf if mode == "farthest" else np.inf
    pick = np.fmax if mode == "farthest" else np.fmin
    for _ in range(iterations):
        holes = np.isnan(out)
        if not holes.any():
            break
        padded = np.pad(out, 1, constant_values=np.nan)
        best = np.full((h, w), fill_value, dtype=np.float32)
        for dv in (0, 1, 2):
            for du in (0, 1, 2):
                if (dv, du) != (1, 1):
                    best = pick(best, padded[dv : dv + h, du : du + w])
        found = holes & np.isfinite(best)
        out[found] = best[found]
    return out


@dataclass(frozen=True)
class SensorDepthConfig:
    """How raw sensor depth becomes AimBot depth.

    Attributes:
        depth_scale: metres per depth unit of integer depth (RealSense: 0.001); ignored for float depth
            (already metres).
        min_m, max_m: readings outside ``[min_m, max_m]`` metres become holes (RealSense reports
            spurious far values on dark or specular surfaces).
        fill_iterations: passes of :func:`fill_holes` (0: none).
        fill_mode: ``"farthest"`` or ``"nearest"``.
    """

    depth_scale: float = REALSENSE_DEPTH_SCALE
    min_m: float = 0.0
    max_m: float = np.inf
    fill_iterations: int = 0
    fill_mode: FillMode = "farthest"


def sensor_depth(
    raw: ArrayLike,
    color_intrinsics: Intrinsics,
    config: SensorDepthConfig = SensorDepthConfig(),
    *,
    depth_intrinsics: Intrinsics | None = None,
    color_from_depth: ArrayLike | None = None,
) -> NDArray[np.float32]:
    """Sensor depth (uint16 counts or float metres) to metric depth pixel-aligned with the colour image.

    Two cases:
        * already aligned to colour (the SDK's ``rs.align``, or a registered sensor): leave
          ``color_from_depth`` out; a size mismatch is fixed by :func:`resize_depth_nearest`;
        * not aligned: pass ``depth_intrinsics`` and ``color_from_depth``; the depth is reprojected
          with :func:`align_depth_to_color`.

    Convention:
        Integer depth times ``config.depth_scale`` is metres; zeros, non-finite values and readings
        outside ``[min_m, max_m]`` are holes (NaN in the output); output is z-depth along the colour
        camera's optical axis, ``(H_c, W_c)`` float32 metres.

    Args:
        raw: ``(H_d, W_d)`` depth image (uint16 counts or float metres).
        color_intrinsics: the colour stream's intrinsics (output size).
        config: scale, valid range and hole filling.
        depth_intrinsics: the depth stream's intrinsics (needed with ``color_from_depth``).
        color_from_depth: ``(4, 4)`` depth-to-colour camera transform, metres.
    """
    array = np.asarray(raw)
    scale = config.depth_scale if array.dtype.kind in "iu" else None
    metres = metric_depth(array, depth_scale=scale)
    if metres.ndim != 2:
        raise fail("raw", f"has shape {np.shape(raw)}", "pass one (H, W) depth image")
    metres[(metres < config.min_m) | (metres > config.max_m)] = np.nan
    if color_from_depth is not None:
        if depth_intrinsics is None:
            raise fail(
                "depth_intrinsics",
                "is missing while color_from_depth is given",
                "pass the depth stream's Intrinsics to reproject depth into the colour camera",
            )
        metres = align_depth_to_color(metres, depth_intrinsics, color_intrinsics, color_from_depth)
    else:
        metres = resize_depth_nearest(metres, color_intrinsics.width, color_intrinsics.height)
    if config.fill_iterations:
        metres = fill_holes(metres, config.fill_iterations, config.fill_mode)
    return np.ascontiguousarray(metres, dtype=np.float32)
