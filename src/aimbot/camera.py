"""Pinhole camera: intrinsics, pose and image size."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from aimbot.errors import fail
from aimbot.geometry import (
    FloatArray,
    as_float_array,
    check_rigid,
    euler_to_matrix,
    invert_rigid,
    project_points,
    rigid_transform,
    transform_points,
)


def _frozen(array: FloatArray) -> FloatArray:
    array = np.array(array, dtype=np.float64)
    array.setflags(write=False)
    return array


def intrinsics_from_fov(fovy_deg: float, width: int, height: int) -> FloatArray:
    """Intrinsics ``(3, 3)`` of an ideal symmetric pinhole with vertical field of view ``fovy_deg``.

    Convention:
        Square pixels (``fx == fy``), pixel centres at integer coordinates, so the principal point is
        ``((W - 1) / 2, (H - 1) / 2)``. This is how MuJoCo cameras (``cam_fovy``) image the scene.
    """
    if not 0 < fovy_deg < 180:
        raise fail("fovy_deg", f"is {fovy_deg}", "pass the vertical field of view in degrees, in (0, 180)")
    f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2)
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False)
class Camera:
    """A pinhole camera looking at the world.

    Convention:
        OpenCV camera axes (x right, y down, z forward); pixel centres at integer coordinates, the
        image spans ``[-0.5, width - 0.5) x [-0.5, height - 0.5)``; metres.

    Attributes:
        K: ``(3, 3)`` intrinsics ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`` in pixels.
        cam_from_world: ``(4, 4)`` rigid transform from world to camera coordinates (the paper's E),
            or ``(F, 4, 4)`` for a camera that moves over ``F`` frames (a wrist camera, batch calls).
        width: image width in pixels (number of columns).
        height: image height in pixels (number of rows).
        world_from_cam: the inverse pose, ``(4, 4)`` or ``(F, 4, 4)`` (derived).
        projection: ``K @ cam_from_world[..., :3, :]``, ``(3, 4)`` or ``(F, 3, 4)``, world points to
            homogeneous pixels; its last row gives the camera-frame depth z, as K's last row is
            ``[0, 0, 1]`` (derived).
        num_frames: ``F`` for a moving camera, ``None`` for a single pose (derived).
        shape: ``(height, width)``, the leading shape of its images (derived).
    """

    K: FloatArray
    cam_from_world: FloatArray
    width: int
    height: int
    world_from_cam: FloatArray = field(init=False, repr=False)
    projection: FloatArray = field(init=False, repr=False)
    num_frames: int | None = field(init=False, repr=False)
    shape: tuple[int, int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        k = as_float_array(self.K, "K", (3, 3))
        if k.shape != (3, 3):
            raise fail("K", f"has shape {k.shape}", "pass one 3x3 intrinsic matrix")
        if k[0, 0] <= 0 or k[1, 1] <= 0:
            raise fail("K", f"has focal lengths fx={k[0, 0]}, fy={k[1, 1]}", "focal lengths must be > 0 pixels")
        if np.any(np.abs(k[2] - [0.0, 0.0, 1.0]) > 1e-9) or abs(k[1, 0]) > 1e-9:
            raise fail(
                "K",
                "is not an upper-triangular intrinsic matrix with last row [0, 0, 1]",
                "pass [[fx, s, cx], [0, fy, cy], [0, 0, 1]]",
            )
        pose = check_rigid(self.cam_from_world, "cam_from_world")
        if pose.ndim not in (2, 3):
            raise fail("cam_from_world", f"has shape {pose.shape}", "pass (4, 4) or (F, 4, 4)")
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | np.integer) or value <= 0:
                raise fail(name, f"is {value!r}", "pass a positive integer number of pixels")
        object.__setattr__(self, "K", _frozen(k))
        object.__setattr__(self, "cam_from_world", _frozen(pose))
        object.__setattr__(self, "world_from_cam", _frozen(invert_rigid(pose)))
        object.__setattr__(self, "projection", _frozen(k @ pose[..., :3, :]))
        object.__setattr__(self, "num_frames", None if pose.ndim == 2 else pose.shape[0])
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        object.__setattr__(self, "shape", (self.height, self.width))

    @classmethod
    def from_world_from_cam(cls, K: ArrayLike, world_from_cam: ArrayLike, width: int, height: int) -> Camera:
        """Build a camera from its pose in the world (``(4, 4)`` or ``(F, 4, 4)``), e.g. a calibration.

        Convention:
            ``world_from_cam`` maps camera-frame points (OpenCV axes) to world points, metres.
        """
        return cls(
            np.asarray(K, dtype=np.float64), invert_rigid(check_rigid(world_from_cam, "world_from_cam")), width, height
        )

    @classmethod
    def from_pose6(
        cls,
        K: ArrayLike,
        xyz_euler: ArrayLike,
        width: int,
        height: int,
        axes: str = "xyz",
        degrees: bool = False,
    ) -> Camera:
        """Build a camera from a 6-vector ``[x, y, z, a, b, c]`` of ``world_from_cam`` (DROID's format).

        Convention:
            Position in metres; Euler angles in SciPy's naming (lower-case extrinsic, DROID uses
            extrinsic ``"xyz"``), radians unless ``degrees``; OpenCV camera axes.
        """
        pose = as_float_array(xyz_euler, "xyz_euler", (6,))
        world_from_cam = rigid_transform(euler_to_matrix(pose[..., 3:], axes, degrees), pose[..., :3])
        return cls.from_world_from_cam(K, world_from_cam, width, height)

    @classmethod
    def look_at(
        cls,
        K: ArrayLike,
        eye: ArrayLike,
        target: ArrayLike,
        width: int,
        height: int,
        up: ArrayLike = (0.0, 0.0, 1.0),
    ) -> Camera:
        """A camera at ``eye`` whose optical axis passes through ``target`` (world points, metres).

        Convention:
            OpenCV camera axes: +z towards ``target``, +y (image down) as close to ``-up`` as possible.
        """
        eye_w = as_float_array(eye, "eye", (3,))
        forward = as_float_array(target, "target", (3,)) - eye_w
        right = np.cross(forward, as_float_array(up, "up", (3,)))
        if np.linalg.norm(forward) < 1e-9 or np.linalg.norm(right) < 1e-9:
            raise fail("target", "coincides with eye or lies straight along up", "pick another target or up")
        forward /= np.linalg.norm(forward)
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        return cls.from_world_from_cam(
            K, rigid_transform(np.stack([right, down, forward], axis=1), eye_w), width, height
        )

    def frame(self, index: int) -> Camera:
        """The single-pose camera of frame ``index`` (itself when the camera has a single pose)."""
        if self.cam_from_world.ndim == 2:
            return self
        return Camera(self.K, self.cam_from_world[index], self.width, self.height)

    def resized(self, width: int, height: int) -> Camera:
        """The same camera imaging at another resolution (intrinsics scaled, pose unchanged).

        Convention:
            Pixel centres at integers: ``u' = sx (u + 0.5) - 0.5`` with ``sx = width / self.width``,
            so ``fx' = sx fx`` and ``cx' = sx (cx + 0.5) - 0.5`` (likewise for v).
        """
        sx, sy = width / self.width, height / self.height
        k = np.array(self.K)
        k[0, :] *= sx
        k[1, :] *= sy
        k[0, 2] += 0.5 * sx - 0.5
        k[1, 2] += 0.5 * sy - 0.5
        return Camera(k, self.cam_from_world, width, height)

    def project(self, points_world: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Project world points ``(*, N, 3)`` to pixels.

        Convention:
            ``p_cam = cam_from_world @ p_world``; OpenCV axes; pixel centres at integers; metres.

        Returns:
            ``uv`` ``(*, N, 2)`` (NaN behind the camera) and ``z`` ``(*, N)``, depth in metres.
        """
        points = as_float_array(points_world, "points_world", (3,))
        return project_points(self.K, transform_points(self.cam_from_world, points))
