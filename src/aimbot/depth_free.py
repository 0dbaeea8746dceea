"""Depth for cameras that have none: a plane's depth image, or a user-supplied monocular estimator's.

The trace needs metric depth per pixel. Many released datasets have RGB only; these depth sources make a
depth image that the standard march reads unchanged (see ``docs/depth-free.md`` for what each gives up):

* :class:`Plane` / :func:`plane_depth`: the depth of a plane (the table) seen by the camera, by ray-plane
  intersection from ``K`` and ``cam_from_world``. Anything standing on the plane is invisible to it.
* :func:`estimator_depth`: the output of a callable ``rgb -> metric depth`` (a monocular depth network),
  validated like any depth image.
* :func:`depth_from`: either of them from one argument (``"plane:z=0.8"``, a :class:`Plane` or a callable).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aimbot.camera import Camera
from aimbot.depth import metric_depth
from aimbot.errors import InputError, check_instance, fail
from aimbot.geometry import FloatArray, as_float_array

#: A monocular depth estimator: RGB ``(H, W, 3)`` uint8 in, metric z-depth ``(H, W)`` (metres) out.
DepthEstimator = Callable[[NDArray[np.uint8]], ArrayLike]


def pixel_rays(camera: Camera) -> FloatArray:
    """Camera-frame rays ``(H, W, 3)`` through every pixel centre, scaled so their z component is 1.

    Convention:
        OpenCV camera axes, pixel centres at integer coordinates: ``ray = K^-1 (u, v, 1)``; a point at
        z-depth ``d`` along pixel ``(u, v)``'s ray is ``d * ray`` (metres).
    """
    v, u = np.meshgrid(np.arange(camera.height, dtype=float), np.arange(camera.width, dtype=float), indexing="ij")
    pixels = np.stack([u, v, np.ones_like(u)], axis=-1)
    return pixels @ np.linalg.inv(camera.K).T


@dataclass(frozen=True)
class Plane:
    """A plane in world coordinates: the points ``x`` with ``normal . x = offset_m``.

    Convention:
        World frame, metres; ``normal`` is normalised on construction (its sign does not matter to the
        depth). robosuite's Lift table top is ``Plane.horizontal(0.8)``: ``z = 0.8`` m.

    Attributes:
        normal: ``(3,)`` unit normal.
        offset_m: signed distance of the plane from the world origin along ``normal``, metres.
    """

    normal: tuple[float, float, float]
    offset_m: float

    def __post_init__(self) -> None:
        normal = as_float_array(self.normal, "Plane.normal", (3,))
        length = float(np.linalg.norm(normal)) if normal.shape == (3,) else 0.0
        if not length > 1e-12 or not np.isfinite(length):
            raise fail("Plane.normal", f"is {self.normal!r}", "pass a finite non-zero 3-vector, e.g. (0, 0, 1)")
        offset = float(as_float_array(self.offset_m, "Plane.offset_m", ()))
        if not np.isfinite(offset):
            raise fail("Plane.offset_m", f"is {self.offset_m!r}", "pass finite metres")
        object.__setattr__(self, "normal", tuple(float(c) for c in normal / length))
        object.__setattr__(self, "offset_m", offset / length)

    @classmethod
    def horizontal(cls, height_m: float) -> Plane:
        """The plane ``z = height_m`` (a table top in a z-up world)."""
        return cls((0.0, 0.0, 1.0), height_m)

    @classmethod
    def fit(cls, points_world: ArrayLike) -> Plane:
        """The least-squares plane through ``(N, 3)`` world points (N >= 3, not collinear), metres.

        E.g. end-effector positions recorded while touching the table, or a calibration target's corners.
        """
        points = as_float_array(points_world, "points_world", (3,)).reshape(-1, 3)
        if len(points) < 3 or not np.all(np.isfinite(points)):
            raise fail("points_world", f"holds {len(points)} points", "pass at least 3 finite points (N, 3)")
        centre = points.mean(axis=0)
        _, singular, vt = np.linalg.svd(points - centre)
        if singular[1] <= 1e-9 * max(singular[0], 1e-12):
            raise fail("points_world", "are collinear (or coincide)", "pass points spanning a plane")
        normal = vt[2]
        return cls(tuple(normal), float(normal @ centre))

    @classmethod
    def from_spec(cls, text: str) -> Plane:
        """Parse ``"z=0.8"`` (also ``x=``, ``y=``) or ``"a,b,c,d"`` (the plane ``a x + b y + c z = d``), metres."""
        check_instance(text, str, "plane", 'a string such as "z=0.8" or "0,0,1,0.8"')
        fix = 'write "z=<metres>" (or x=, y=) or "a,b,c,d" for a x + b y + c z = d'
        spec = text.strip().replace(" ", "")
        try:
            if "=" in spec:
                axis, value = spec.split("=", 1)
                if axis not in ("x", "y", "z"):
                    raise fail("plane", f"is {text!r}", fix)
                normal = tuple(1.0 if axis == name else 0.0 for name in "xyz")
                return cls(normal, float(value))  # type: ignore[arg-type]
            a, b, c, d = (float(part) for part in spec.split(","))
        except ValueError:
            raise fail("plane", f"is {text!r}", fix) from None
        return cls((a, b, c), d)

    def depth(self, camera: Camera) -> NDArray[np.float32]:
        """:func:`plane_depth` of this plane in ``camera``."""
        return plane_depth(camera, self)


def plane_depth(camera: Camera, plane: Plane) -> NDArray[np.float32]:
    """The metric depth image of ``plane`` alone as ``camera`` would see it.

    Convention:
        Metric z-depth along the optical axis, metres, float32, ``(H, W)`` for a single-pose camera or
        ``(F, H, W)`` for a moving one (one image per pose). Pixel centres at integer coordinates, OpenCV
        camera axes. Pixels whose ray misses the plane (parallel to it, or meeting it behind the camera)
        are holes (NaN), which the trace treats by ``TraceConfig.holes`` ("pass": free space).

    Args:
        camera: intrinsics, image size and pose(s).
        plane: the plane in world coordinates.
    """
    check_instance(camera, Camera, "camera", "an aimbot.Camera")
    check_instance(plane, Plane, "plane", "an aimbot.depth_free.Plane")
    rays_cam = pixel_rays(camera)
    normal = np.asarray(plane.normal)
    poses = camera.world_from_cam.reshape(-1, 4, 4)
    images = np.empty((len(poses), camera.height, camera.width), dtype=np.float32)
    for index, world_from_cam in enumerate(poses):
        # normal . (origin + d * R ray) = offset  ->  d = (offset - normal . origin) / (normal . R ray)
        normal_cam = world_from_cam[:3, :3].T @ normal
        along = rays_cam @ normal_cam
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = (plane.offset_m - normal @ world_from_cam[:3, 3]) / along
        depth[~(depth > 0) | ~np.isfinite(depth)] = np.nan
        images[index] = depth
    return images[0] if camera.num_frames is None else images


def estimator_depth(estimator: DepthEstimator, rgb: ArrayLike, depth_scale: float | None = None) -> NDArray[np.float32]:
    """Run a monocular depth ``estimator`` on ``rgb`` and validate its output like any depth image.

    Convention:
        ``estimator(rgb)`` gets the ``(H, W, 3)`` uint8 image as given and must return metric z-depth
        ``(H, W)`` or ``(H, W, 1)`` aligned to it: float metres, or integers with ``depth_scale`` (metres
        per unit). Relative (scale-free) or inverse depth is wrong input: convert it to metres first.
        Non-finite or ``<= 0`` values become holes (NaN), as :func:`aimbot.metric_depth` does.

    Returns:
        ``(H, W)`` float32 metres.

    Raises:
        InputError: the output is not an image of numbers of the RGB image's size, or has no valid pixel.
    """
    if not callable(estimator):
        raise fail("estimator", f"is a {type(estimator).__name__}", "pass a callable rgb -> metric depth (H, W)")
    image = np.asarray(rgb)
    if image.ndim != 3 or image.shape[2] != 3:
        raise fail("rgb", f"has shape {image.shape}", "pass one (H, W, 3) image")
    try:
        try:
            output = np.asarray(estimator(image))
        except ValueError:  # ragged nested sequences
            raise fail("depth", "is not a rectangular array", "return an (H, W) array") from None
        depth = metric_depth(output, depth_scale=depth_scale)
    except InputError as error:
        raise fail("estimator output", str(error), "return metric depth (H, W) in metres") from None
    if depth.shape != image.shape[:2]:
        raise fail(
            "estimator output",
            f"has shape {depth.shape} for an image of {image.shape[:2]} (H, W)",
            "return one depth per pixel, aligned to the RGB image (resize it to the image first)",
        )
    if not np.isfinite(depth).any():
        raise fail("estimator output", "has no valid pixel (all NaN, infinite or <= 0)", "return metres > 0")
    return depth


DepthSource = Plane | DepthEstimator | str


def depth_from(source: DepthSource, rgb: ArrayLike, camera: Camera) -> NDArray[np.float32]:
    """A depth image for a camera without depth, from ``source``.

    Args:
        source: a :class:`Plane`, a spec ``"plane:z=0.8"`` / ``"plane:a,b,c,d"`` (see
            :meth:`Plane.from_spec`), or a :data:`DepthEstimator` callable.
        rgb: ``(H, W, 3)`` image the depth is for (read by an estimator; its size is checked).
        camera: the camera of ``rgb`` (single pose).

    Returns:
        ``(H, W)`` float32 metric z-depth, metres; NaN holes.
    """
    image = np.asarray(rgb)
    if image.shape[:2] != camera.shape:
        raise fail("rgb", f"has shape {image.shape} for a camera of {camera.shape} (H, W)", "pass the camera's image")
    if isinstance(source, str):
        kind, _, spec = source.partition(":")
        if kind != "plane" or not spec:
            raise fail("depth source", f"is {source!r}", 'write "plane:z=<metres>" or "plane:a,b,c,d"')
        source = Plane.from_spec(spec)
    if isinstance(source, Plane):
        if camera.num_frames is not None:
            raise fail("camera", f"has {camera.num_frames} poses", "pass the single-pose camera of this image")
        return plane_depth(camera, source)
    return estimator_depth(source, image)
