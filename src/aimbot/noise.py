"""The misalignment noise of :class:`aimbot.Jitter`: frame keys every machine computes alike, and the noise
drawn from them.

One definition for every path that draws a jittering style: the core (:func:`aimbot.render.jittered`, so
``shooting_line``, ``augment``, ``render_batch``, ``annotate`` and the dataset jobs) and the tensor engine
(:mod:`aimbot.torch.jitter`, which hands its key values here). A frame therefore gets the same noise on any
machine, in any batch, and from either engine.

Why rounding: the key values include numbers the code derives (the end-effector's rotation matrix from its
quaternion, a wrist camera's ``cam_from_world`` from a matrix product), whose last bits depend on the CPU
(fused multiply-add), the BLAS, numba/LLVM and the tensor device. Keying on their raw bytes made the
``random`` and ``calibration_noise`` presets reproducible on one machine only. Each value is rounded to a
multiple of :data:`KEY_RESOLUTION` first: two computations of the same pose a few float64 ulps apart
(about 1e-16) then give the same key unless a value lies within those ulps of a rounding boundary, a chance
of about 2e-10 per value (some 5e-9 per frame of 24 values).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from aimbot.geometry import axis_angle_to_matrix

#: The resolution the key values are rounded to: 2^-20, about 0.95 micrometres for positions and
#: translations (metres) and 0.95e-6 for rotation-matrix entries (about 0.05 millidegrees). Poses closer
#: than that share their noise (a still robot keeps its misalignment, as it always did).
KEY_RESOLUTION = 2.0**-20

#: Values beyond this many resolution steps are clipped before the integer conversion (about 4.4e12 m).
_KEY_LIMIT = 2.0**62

_MASK32 = 0xFFFFFFFF
_GOLDEN32 = 0x9E3779B9

#: Normal draws per frame: a rotation axis (3), its angle (1) and the position shift (3).
NOISE_DRAWS = 7


def _mix(x: NDArray[np.uint32]) -> NDArray[np.uint32]:
    """A 32-bit integer hash (the "lowbias32" finaliser) of ``uint32`` arrays (products wrap modulo 2^32)."""
    x = x ^ (x >> np.uint32(16))
    x = x * np.uint32(0x7FEB352D)
    x = x ^ (x >> np.uint32(15))
    x = x * np.uint32(0x846CA68B)
    return x ^ (x >> np.uint32(16))


def _words(integers: NDArray[np.int64]) -> NDArray[np.uint32]:
    """The low and high 32-bit words of ``integers`` ``(B, D)`` side by side, ``(B, 2 D)`` uint32."""
    bits = integers.view(np.uint64)
    return np.concatenate([bits & _MASK32, bits >> np.uint64(32)], axis=1).astype(np.uint32)


def frame_keys(values: ArrayLike, extra: ArrayLike | None = None) -> NDArray[np.uint32]:
    """``(B,)`` uint32 keys of each frame's key ``values`` ``(B, D)``, rounded to :data:`KEY_RESOLUTION`.

    Convention:
        ``values`` in metres (positions, translations) or unitless (rotation entries); the same rounded
        values in the same order give the same key on every machine. ``extra`` ``(B,)`` non-negative
        integers (a previous key, a frame index) are mixed in when given: :func:`camera_values` keys chain
        a camera onto its frame's key that way.
    """
    array = np.asarray(values, dtype=np.float64)
    array = array.reshape(array.shape[0], -1)
    steps = np.clip(np.rint(array / KEY_RESOLUTION), -_KEY_LIMIT, _KEY_LIMIT)
    words = _words(np.ascontiguousarray(steps.astype(np.int64)))
    salt = (np.arange(1, words.shape[1] + 1, dtype=np.uint64) * _GOLDEN32 & _MASK32).astype(np.uint32)
    key = _mix(_mix(words ^ salt).sum(axis=1, dtype=np.uint32))
    if extra is not None:
        extra_words = np.asarray(extra).astype(np.uint64) & _MASK32
        key = _mix(key ^ extra_words.astype(np.uint32))
    return key


def pose_values(rotation: ArrayLike, translation: ArrayLike) -> NDArray[np.float64]:
    """The key values of rigid poses: ``[R | t]`` ``(B, 3, 4)`` flattened row by row to ``(B, 12)``.

    Convention:
        ``rotation`` ``(B, 3, 3)``, ``translation`` ``(B, 3)`` metres; the rotation matrix, not a
        quaternion, so quaternion order and sign (``q`` and ``-q``) do not change the key.
    """
    r = np.asarray(rotation, dtype=np.float64).reshape(-1, 3, 3)
    t = np.asarray(translation, dtype=np.float64).reshape(-1, 3, 1)
    return np.concatenate([r, t], axis=2).reshape(-1, 12)


def camera_values(cam_from_world: ArrayLike) -> NDArray[np.float64]:
    """The key values of camera poses ``(B, 4, 4)`` (metres): their top three rows, ``(B, 12)``."""
    poses = np.asarray(cam_from_world, dtype=np.float64).reshape(-1, 4, 4)
    return poses[:, :3, :].reshape(-1, 12)


def standard_normals(keys: ArrayLike, seed: int, count: int = NOISE_DRAWS) -> NDArray[np.float64]:
    """``(B, count)`` standard normal draws per key: Box-Muller on hashed counters (integer arithmetic up to
    the uniforms, so only the last bits of the logarithm and the cosine can differ between machines)."""
    key_array = np.asarray(keys).astype(np.uint32)
    pairs = (count + 1) // 2
    counters = (np.arange(2 * pairs, dtype=np.uint64) * _GOLDEN32 & _MASK32).astype(np.uint32)
    state = _mix(key_array ^ np.uint32(seed & _MASK32))
    state = _mix(state ^ np.uint32((seed >> 32) & _MASK32))
    bits = _mix(state[:, None] + counters)
    uniform = ((bits >> np.uint32(8)).astype(np.float64) + 0.5) * 2.0**-24  # in (0, 1)
    radius = np.sqrt(-2.0 * np.log(uniform[:, 0::2]))
    angle = 2.0 * np.pi * uniform[:, 1::2]
    return np.concatenate([radius * np.cos(angle), radius * np.sin(angle)], axis=1)[:, :count]


def motions(
    keys: ArrayLike, seed: int, position_std_m: float, rotation_std_deg: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The noise of each key: rotations ``(B, 3, 3)`` by a Gaussian angle (``rotation_std_deg``) about a
    uniformly random axis, and Gaussian shifts ``(B, 3)`` of ``position_std_m`` per axis (metres)."""
    noise = standard_normals(keys, seed)
    axis = noise[:, :3] / np.linalg.norm(noise[:, :3], axis=1, keepdims=True)
    turn = axis_angle_to_matrix(axis * (np.radians(rotation_std_deg) * noise[:, 3:4]))
    return turn, position_std_m * noise[:, 4:7]
