"""Rotations, rigid transforms and pinhole projection.

All functions are vectorised over leading axes ``*`` and never modify their inputs.
Conventions are those of ``docs/conventions.md``; each function repeats the ones it uses.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aimbot.errors import check_choice, check_instance, fail
from aimbot.kernels import kernel

QuatOrder = Literal["xyzw", "wxyz"]
QUAT_ORDERS: tuple[str, ...] = ("xyzw", "wxyz")
RIGID_TOLERANCE = 1e-4

FloatArray = NDArray[np.float64]
_FLOAT64 = np.dtype(np.float64)  # native byte order


def as_float_array(value: ArrayLike, name: str, shape_tail: tuple[int, ...]) -> FloatArray:
    """Convert ``value`` to a finite float64 array whose trailing axes are ``shape_tail``.

    Args:
        value: anything ``np.asarray`` accepts.
        name: argument name used in the error message.
        shape_tail: required trailing shape, e.g. ``(4, 4)``; leading axes are free.

    Raises:
        InputError: wrong trailing shape, non-numeric dtype or non-finite entries.
    """
    array = _real_numbers(value, name).astype(np.float64, copy=False)
    if array.ndim < len(shape_tail) or array.shape[array.ndim - len(shape_tail) :] != shape_tail:
        wanted = "(*, " + ", ".join(map(str, shape_tail)) + ")"
        raise fail(name, f"has shape {array.shape}", f"pass an array of shape {wanted}")
    if not np.all(np.isfinite(array)):
        raise fail(name, "contains NaN or infinity", "pass finite values")
    return array


def unit_vectors(vectors: FloatArray) -> FloatArray:
    """``vectors`` ``(*, N)`` scaled to unit norm, for any finite non-zero vectors (zero ones give NaN).

    Divides by the largest component first: the squared norm of huge (1e200) or tiny (1e-200)
    components would overflow to infinity or underflow to zero.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        scaled = vectors / np.max(np.abs(vectors), axis=-1, keepdims=True)
        return scaled / np.linalg.norm(scaled, axis=-1, keepdims=True)


def owned_float_array(value: ArrayLike, name: str) -> FloatArray:
    """A new C-contiguous float64 copy of real numbers ``value`` (never the caller's array).

    Raises:
        InputError: naming ``name`` when ``value`` holds other than integers or floats (strings, bools,
            complex numbers, objects) or is ragged.
    """
    # The common case, per frame: a plain copy. Identity first (cheap); equality catches the equal dtype
    # objects that unpickling makes (arrays sent to worker processes, Ray tasks).
    if type(value) is np.ndarray and (value.dtype is _FLOAT64 or value.dtype == _FLOAT64):
        return value.copy()
    return np.array(_real_numbers(value, name), dtype=np.float64, order="C")


def _real_numbers(value: ArrayLike, name: str) -> np.ndarray:
    """``np.asarray(value)`` when it holds integers or floats; raises naming ``name`` otherwise."""
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as error:
        raise fail(name, f"cannot be read as numbers ({error})", "pass a numeric array") from None
    if array.dtype.kind not in "iuf":
        raise fail(name, f"has dtype {array.dtype}", "pass real numbers (integers or floats)")
    return array


def normalize_quat(quat: ArrayLike, order: str = "xyzw", name: str = "quat") -> FloatArray:
    """Return unit quaternions in ``xyzw`` order.

    Convention:
        ``order`` is ``"xyzw"`` (robosuite, SciPy, ROS) or ``"wxyz"`` (MuJoCo); the result is always
        ``xyzw`` with unit norm.

    Args:
        quat: ``(*, 4)`` quaternions in ``order``.

    Raises:
        InputError: unknown order, wrong shape, non-finite or zero-norm quaternion.
    """
    check_choice(order, QUAT_ORDERS, "quat_order", 'use "xyzw" (robosuite, SciPy) or "wxyz" (MuJoCo)')
    q = as_float_array(quat, name, (4,))
    if order == "wxyz":
        q = q[..., [1, 2, 3, 0]]
    if not np.all(np.any(q, axis=-1)):
        raise fail(name, "has zero norm", "pass a valid rotation quaternion")
    return unit_vectors(q)


def quat_to_matrix(quat: ArrayLike, order: str = "xyzw") -> FloatArray:
    """Rotation matrices ``(*, 3, 3)`` from quaternions ``(*, 4)``.

    Convention:
        ``order`` names the component order, ``"xyzw"`` or ``"wxyz"``; quaternions are normalised.
        The matrix rotates column vectors: ``p_world = R @ p_ee`` for ``R`` of ``world_from_ee``.
    """
    x, y, z, w = np.moveaxis(normalize_quat(quat, order), -1, 0)
    matrix = np.stack(
        [
            1 - 2 * (y * y + z * z),
            2 * (x * y - z * w),
            2 * (x * z + y * w),
            2 * (x * y + z * w),
            1 - 2 * (x * x + z * z),
            2 * (y * z - x * w),
            2 * (x * z - y * w),
            2 * (y * z + x * w),
            1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return matrix.reshape(*matrix.shape[:-1], 3, 3)


def matrix_to_quat(rotation: ArrayLike, order: str = "xyzw") -> FloatArray:
    """Quaternions ``(*, 4)`` from rotation matrices ``(*, 3, 3)``, with ``w >= 0``.

    Convention:
        ``order`` is the component order of the result, ``"xyzw"`` or ``"wxyz"``.
    """
    check_choice(order, QUAT_ORDERS, "order", 'use "xyzw" or "wxyz"')
    m = as_float_array(rotation, "rotation", (3, 3))
    q = _matrices_to_quats(np.ascontiguousarray(m.reshape(-1, 3, 3))).reshape(m.shape[:-2] + (4,))
    return q if order == "xyzw" else q[..., [3, 0, 1, 2]]


@kernel
def _matrices_to_quats(m: np.ndarray) -> np.ndarray:
    """Shepperd's method on ``(N, 3, 3)``: xyzw quaternions with ``w >= 0``.

    Each candidate is the quaternion times 4 times one of its components; the candidate of the largest
    component is the numerically stable one.
    """
    out = np.empty((m.shape[0], 4))
    for n in range(m.shape[0]):
        r = m[n]
        candidates = np.array(
            [
                [1 + r[0, 0] - r[1, 1] - r[2, 2], r[0, 1] + r[1, 0], r[0, 2] + r[2, 0], r[2, 1] - r[1, 2]],
                [r[0, 1] + r[1, 0], 1 - r[0, 0] + r[1, 1] - r[2, 2], r[1, 2] + r[2, 1], r[0, 2] - r[2, 0]],
                [r[0, 2] + r[2, 0], r[1, 2] + r[2, 1], 1 - r[0, 0] - r[1, 1] + r[2, 2], r[1, 0] - r[0, 1]],
                [r[2, 1] - r[1, 2], r[0, 2] - r[2, 0], r[1, 0] - r[0, 1], 1 + r[0, 0] + r[1, 1] + r[2, 2]],
            ]
        )
        best = 0
        for k in range(1, 4):
            if candidates[k, k] > candidates[best, best]:
                best = k
        q = candidates[best] / np.sqrt(np.sum(candidates[best] ** 2))
        out[n] = -q if q[3] < 0 else q
    return out


def _elementary(axis: str, angle: FloatArray) -> FloatArray:
    c, s = np.cos(angle), np.sin(angle)
    one, zero = np.ones_like(angle), np.zeros_like(angle)
    rows = {
        "x": [one, zero, zero, zero, c, -s, zero, s, c],
        "y": [c, zero, s, zero, one, zero, -s, zero, c],
        "z": [c, -s, zero, s, c, zero, zero, zero, one],
    }[axis]
    return np.stack(rows, axis=-1).reshape(*angle.shape, 3, 3)


def euler_to_matrix(angles: ArrayLike, axes: str = "xyz", degrees: bool = False) -> FloatArray:
    """Rotation matrices ``(*, 3, 3)`` from Euler angles ``(*, 3)``.

    Convention:
        SciPy's naming: lower-case ``axes`` (``"xyz"``) are extrinsic rotations about the fixed axes,
        applied in the order given; upper-case (``"XYZ"``) are intrinsic rotations about the moving
        axes. Angles in radians unless ``degrees=True``. DROID stores ``world_from_cam`` as extrinsic
        ``"xyz"``.
    """
    valid = isinstance(axes, str) and len(axes) == 3 and (axes.islower() or axes.isupper())
    if not valid or set(axes.lower()) - set("xyz"):
        raise fail(
            "axes", f"is {axes!r}", 'use three of x/y/z, lower-case extrinsic ("xyz") or upper-case intrinsic ("XYZ")'
        )
    a = as_float_array(angles, "angles", (3,))
    check_instance(degrees, bool | np.bool_, "degrees", "True (degrees) or False (radians)")
    if degrees:
        a = np.deg2rad(a)
    mats = [_elementary(axis, a[..., i]) for i, axis in enumerate(axes.lower())]
    if axes.islower():  # extrinsic: first rotation is applied first, so it is rightmost
        return mats[2] @ mats[1] @ mats[0]
    return mats[0] @ mats[1] @ mats[2]


def axis_angle_to_matrix(rotvec: ArrayLike) -> FloatArray:
    """Rotation matrices ``(*, 3, 3)`` from axis-angle vectors ``(*, 3)`` (Rodrigues' formula).

    Convention:
        The vector's direction is the rotation axis, its norm the angle in radians (right-handed).
    """
    r = as_float_array(rotvec, "rotvec", (3,))
    angle = np.linalg.norm(r, axis=-1)
    safe = np.where(angle < 1e-12, 1.0, angle)
    k = r / safe[..., None]
    kx, ky, kz = np.moveaxis(k, -1, 0)
    zero = np.zeros_like(kx)
    cross = np.stack([zero, -kz, ky, kz, zero, -kx, -ky, kx, zero], axis=-1).reshape(*kx.shape, 3, 3)
    s = np.sin(angle)[..., None, None]
    c = np.cos(angle)[..., None, None]
    return np.eye(3) + s * cross + (1 - c) * (cross @ cross)


def rigid_transform(rotation: ArrayLike, translation: ArrayLike) -> FloatArray:
    """Stack rotations ``(*, 3, 3)`` and translations ``(*, 3)`` into ``(*, 4, 4)`` transforms.

    Convention:
        ``T @ [p, 1] = R @ p + t``: the transform maps source-frame points to the destination frame.
    """
    r = as_float_array(rotation, "rotation", (3, 3))
    t = as_float_array(translation, "translation", (3,))
    batch = np.broadcast_shapes(r.shape[:-2], t.shape[:-1])
    out = np.zeros(batch + (4, 4))
    out[..., :3, :3] = r
    out[..., :3, 3] = t
    out[..., 3, 3] = 1.0
    return out


def _are_rotations(r: FloatArray) -> bool:
    should_be_identity = np.swapaxes(r, -1, -2) @ r
    return bool(np.all(np.abs(should_be_identity - np.eye(3)) <= RIGID_TOLERANCE) and np.all(np.linalg.det(r) > 0))


def check_rotation(rotation: ArrayLike, name: str) -> FloatArray:
    """Validate rotation matrices ``(*, 3, 3)``: orthonormal with determinant +1.

    Raises:
        InputError: naming ``name`` when the matrix is not a rotation (scaled, reflected, sheared).
    """
    r = as_float_array(rotation, name, (3, 3))
    if not _are_rotations(r):
        raise fail(
            name, "is not a rotation (not orthonormal with determinant +1)", "pass an orthonormal R with det(R) = +1"
        )
    return r


def check_rigid(transform: ArrayLike, name: str) -> FloatArray:
    """Validate ``(*, 4, 4)`` rigid transforms (orthonormal rotation, det +1, last row 0 0 0 1).

    Raises:
        InputError: naming ``name`` when the matrix is not a rigid transform (e.g. a projection
        matrix, a scaled matrix or a transposed one).
    """
    t = as_float_array(transform, name, (4, 4))
    if not _are_rotations(t[..., :3, :3]):
        raise fail(
            name,
            "is not a rigid transform (its 3x3 block is not a rotation)",
            "pass a 4x4 [R t; 0 0 0 1] with orthonormal R, det(R)=+1, translation in metres",
        )
    if np.any(np.abs(t[..., 3, :] - np.array([0.0, 0.0, 0.0, 1.0])) > RIGID_TOLERANCE):
        raise fail(name, "has a last row other than [0, 0, 0, 1]", "pass a rigid 4x4 transform")
    return t


def invert_rigid(transform: ArrayLike) -> FloatArray:
    """Invert rigid transforms ``(*, 4, 4)``: ``world_from_cam = invert_rigid(cam_from_world)``."""
    t = as_float_array(transform, "transform", (4, 4))
    r_t = np.swapaxes(t[..., :3, :3], -1, -2)
    out = np.zeros_like(t)
    out[..., :3, :3] = r_t
    out[..., :3, 3] = -(r_t @ t[..., :3, 3:4])[..., 0]
    out[..., 3, 3] = 1.0
    return out


def transform_points(transform: ArrayLike, points: ArrayLike) -> FloatArray:
    """Apply ``(*, 4, 4)`` transforms to points ``(*, N, 3)``: ``dst = R @ src + t``."""
    t = np.asarray(transform, dtype=np.float64)
    p = np.asarray(points, dtype=np.float64)
    return p @ np.swapaxes(t[..., :3, :3], -1, -2) + t[..., None, :3, 3]


def project_points(K: ArrayLike, points_cam: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Pinhole projection of camera-frame points ``(*, N, 3)`` to pixels.

    Convention:
        OpenCV camera axes (x right, y down, z forward); ``u = fx x / z + cx``,
        ``v = fy y / z + cy`` (skew ``K[0, 1]`` honoured); pixel centres at integer coordinates.
        Points with ``z <= 0`` (behind the camera) get ``uv = NaN``.

    Returns:
        ``uv`` ``(*, N, 2)`` in pixels and ``z`` ``(*, N)`` depth along the optical axis in metres.
    """
    k = np.asarray(K, dtype=np.float64)
    p = np.asarray(points_cam, dtype=np.float64)
    z = p[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x_over_z = np.where(z > 0, p[..., 0] / z, np.nan)
        y_over_z = np.where(z > 0, p[..., 1] / z, np.nan)
    u = k[..., 0, 0, None] * x_over_z + k[..., 0, 1, None] * y_over_z + k[..., 0, 2, None]
    v = k[..., 1, 1, None] * y_over_z + k[..., 1, 2, None]
    return np.stack([u, v], axis=-1), z
