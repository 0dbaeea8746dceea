"""Pinhole camera: intrinsics, pose and image size."""

from __future__ import annotations

import numbers
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from aimbot.errors import InputError, check_integer, check_real, fail, wrong_type
from aimbot.geometry import (
    RIGID_TOLERANCE,
    FloatArray,
    as_float_array,
    check_rigid,
    euler_to_matrix,
    invert_rigid,
    owned_float_array,
    project_points,
    rigid_transform,
    transform_points,
)
from aimbot.kernels import all_finite, kernel, per_item

# What _camera_problem finds wrong, by its return code.
(_K_NOT_FINITE, _FOCAL, _NOT_INTRINSIC, _POSE_NOT_FINITE, _NOT_ROTATION, _LAST_ROW) = range(1, 7)


def _camera_error(problem: int, k: FloatArray) -> InputError:
    if problem == _K_NOT_FINITE:
        return fail("K", "contains NaN or infinity", "pass finite values")
    if problem == _FOCAL:
        return fail("K", f"has focal lengths fx={k[0, 0]}, fy={k[1, 1]}", "focal lengths must be > 0 pixels")
    if problem == _NOT_INTRINSIC:
        return fail(
            "K",
            "is not an upper-triangular intrinsic matrix with last row [0, 0, 1]",
            "pass [[fx, s, cx], [0, fy, cy], [0, 0, 1]]",
        )
    if problem == _POSE_NOT_FINITE:
        return fail("cam_from_world", "contains NaN or infinity", "pass finite values")
    if problem == _NOT_ROTATION:
        return fail(
            "cam_from_world",
            "is not a rigid transform (its 3x3 block is not a rotation)",
            "pass a 4x4 [R t; 0 0 0 1] with orthonormal R, det(R)=+1, translation in metres",
        )
    return fail("cam_from_world", "has a last row other than [0, 0, 0, 1]", "pass a rigid 4x4 transform")


@kernel
def _camera_problem(k: np.ndarray, poses: np.ndarray, tolerance: float) -> int:
    """What is wrong with ``K`` ``(3, 3)`` and the rigid ``poses`` ``(4, 4)`` or ``(N, 4, 4)`` by
    :class:`Camera`'s rules.

    Returns a problem code (0: none, else one of ``_K_NOT_FINITE`` ...). The rigidity test is
    :func:`aimbot.geometry.check_rigid`'s: ``|R^T R - I| <= tolerance`` entrywise, ``det R > 0``, last
    row within ``tolerance`` of ``[0, 0, 0, 1]``.
    """
    if not all_finite(k):
        return _K_NOT_FINITE
    if not (k[0, 0] > 0 and k[1, 1] > 0):
        return _FOCAL
    if abs(k[2, 0]) > 1e-9 or abs(k[2, 1]) > 1e-9 or abs(k[2, 2] - 1.0) > 1e-9 or abs(k[1, 0]) > 1e-9:
        return _NOT_INTRINSIC
    if not all_finite(poses):
        return _POSE_NOT_FINITE
    if poses.ndim == 2:  # a compile-time constant: numba compiles one branch per signature
        return _pose_problem(poses, tolerance)
    for n in range(poses.shape[0]):
        problem = _pose_problem(poses[n], tolerance)
        if problem:
            return problem
    return 0


@kernel(inline=True)
def _pose_problem(t: np.ndarray, tolerance: float) -> int:
    """:func:`_camera_problem` for one finite pose ``t`` ``(4, 4)``."""
    for i in range(3):
        for j in range(3):
            dot = t[0, i] * t[0, j] + t[1, i] * t[1, j] + t[2, i] * t[2, j]
            if not abs(dot - (1.0 if i == j else 0.0)) <= tolerance:
                return _NOT_ROTATION
    det = (
        t[0, 0] * (t[1, 1] * t[2, 2] - t[1, 2] * t[2, 1])
        - t[0, 1] * (t[1, 0] * t[2, 2] - t[1, 2] * t[2, 0])
        + t[0, 2] * (t[1, 0] * t[2, 1] - t[1, 1] * t[2, 0])
    )
    if not det > 0:
        return _NOT_ROTATION
    if abs(t[3, 0]) > tolerance or abs(t[3, 1]) > tolerance or abs(t[3, 2]) > tolerance or abs(t[3, 3] - 1) > tolerance:
        return _LAST_ROW
    return 0


@kernel(inline=True)
def projection_into(k: np.ndarray, cam_from_world: np.ndarray, out: np.ndarray) -> None:
    """Write ``K @ cam_from_world[:3, :]`` ``(3, 4)`` into ``out``: world points to homogeneous pixels.

    The one formula of :attr:`Camera.projection`; the cue kernels apply it to each pose themselves.
    """
    for i in range(3):
        for j in range(4):
            out[i, j] = k[i, 0] * cam_from_world[0, j] + k[i, 1] * cam_from_world[1, j] + k[i, 2] * cam_from_world[2, j]


@kernel
def _projections(k: np.ndarray, poses: np.ndarray, out: np.ndarray) -> None:
    """:func:`projection_into` for ``poses`` ``(N, 4, 4)`` into ``out`` ``(N, 3, 4)``."""
    for n in range(poses.shape[0]):
        projection_into(k, poses[n], out[n])


@kernel
def _inverses(poses: np.ndarray, out: np.ndarray) -> None:
    """Write the inverses ``[R^T, -R^T t; 0 0 0 1]`` of rigid ``poses`` ``(N, 4, 4)`` into ``out``."""
    out[:] = 0.0
    for n in range(poses.shape[0]):
        t = poses[n]
        for i in range(3):
            for j in range(3):
                out[n, i, j] = t[j, i]
            out[n, i, 3] = -(t[0, i] * t[0, 3] + t[1, i] * t[1, 3] + t[2, i] * t[2, 3])
        out[n, 3, 3] = 1.0


def intrinsics_from_fov(fovy_deg: float, width: int, height: int) -> FloatArray:
    """Intrinsics ``(3, 3)`` of an ideal symmetric pinhole with vertical field of view ``fovy_deg``.

    Convention:
        Square pixels (``fx == fy``), pixel centres at integer coordinates, so the principal point is
        ``((W - 1) / 2, (H - 1) / 2)``. This is how MuJoCo cameras (``cam_fovy``) image the scene.
    """
    fix = "pass the vertical field of view in degrees, in (0, 180)"
    if not 0 < check_real(fovy_deg, "fovy_deg", fix) < 180:
        raise fail("fovy_deg", f"is {fovy_deg}", fix)
    width = check_integer(width, "width", "pass a positive integer number of pixels", minimum=1)
    height = check_integer(height, "height", "pass a positive integer number of pixels", minimum=1)
    f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2)
    return np.array([[f, 0.0, (width - 1) / 2], [0.0, f, (height - 1) / 2], [0.0, 0.0, 1.0]])


@dataclass(frozen=True, eq=False, init=False)  # its own __init__: the generated one costs a microsecond more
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
        world_from_cam: the inverse pose, ``(4, 4)`` or ``(F, 4, 4)`` (derived on first access).
        projection: ``K @ cam_from_world[..., :3, :]``, ``(3, 4)`` or ``(F, 3, 4)``, world points to
            homogeneous pixels; its last row gives the camera-frame depth z, as K's last row is
            ``[0, 0, 1]`` (derived on first access).
        num_frames: ``F`` for a moving camera, ``None`` for a single pose (derived).
        shape: ``(height, width)``, the leading shape of its images (derived).
    """

    K: FloatArray
    cam_from_world: FloatArray
    width: int
    height: int
    num_frames: int | None = field(init=False, repr=False)
    shape: tuple[int, int] = field(init=False, repr=False)

    def __init__(self, K: ArrayLike, cam_from_world: ArrayLike, width: int, height: int) -> None:
        # Runs for every frame of a moving (wrist) camera: the checks are one compiled call (a microsecond)
        # instead of some thirty small NumPy operations.
        k = owned_float_array(K, "K")
        if k.shape != (3, 3):
            raise fail("K", f"has shape {k.shape}", "pass one 3x3 intrinsic matrix")
        pose = owned_float_array(cam_from_world, "cam_from_world")
        if pose.ndim not in (2, 3) or pose.shape[-2:] != (4, 4):
            raise fail("cam_from_world", f"has shape {pose.shape}", "pass (4, 4) or (F, 4, 4)")
        if not (type(width) is int and type(height) is int and width > 0 and height > 0):  # else the common case
            for name, value in (("width", width), ("height", height)):
                if type(value) is not int and (isinstance(value, bool) or not isinstance(value, numbers.Integral)):
                    raise wrong_type(name, value, "a positive integer number of pixels")
                if value <= 0:
                    raise fail(name, f"is {value!r}", "pass a positive integer number of pixels")
            width, height = int(width), int(height)
        k.setflags(write=False)
        pose.setflags(write=False)
        problem = _camera_problem(k, pose, RIGID_TOLERANCE)
        if problem:
            raise _camera_error(problem, k)
        # Straight into the instance dict, not a frozen-dataclass __setattr__ per attribute (this runs per
        # frame); item by item costs half a microsecond less than one dict.update(**keywords).
        attributes = self.__dict__
        attributes["K"] = k
        attributes["cam_from_world"] = pose
        attributes["num_frames"] = None if pose.ndim == 2 else pose.shape[0]
        attributes["width"] = width
        attributes["height"] = height
        attributes["shape"] = (height, width)

    # Derived on first access, not per construction: a wrist camera is built every frame, and the cue
    # kernels project with K and cam_from_world themselves (projection_into).
    @cached_property
    def world_from_cam(self) -> FloatArray:
        """The inverse pose ``(4, 4)`` or ``(F, 4, 4)``: camera-frame points to world points (metres)."""
        return per_item(_inverses, self.cam_from_world, 2, (4, 4))

    @cached_property
    def projection(self) -> FloatArray:
        """``K @ cam_from_world[..., :3, :]`` ``(3, 4)`` or ``(F, 3, 4)``: world points to homogeneous pixels."""
        return per_item(_projections, self.cam_from_world, 2, (3, 4), self.K)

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
