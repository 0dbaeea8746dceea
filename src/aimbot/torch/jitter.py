"""The "random" control on tensors: end-effector poses misaligned by a noise seeded per sample.

The core (:func:`aimbot.render.jittered`) seeds NumPy's generator with the jitter seed and the pose's
bytes, one frame at a time. A batch on a GPU cannot afford a generator per frame, so the noise here comes
from a counter-based hash of the same key material (the seed and the pose's float32 bit patterns, plus an
optional per-sample key such as the frame index): a given sample is always perturbed the same way, on
any device and in any batch, and all cameras of a sample see the same misaligned pose. The distribution
is the core's (Gaussian position noise, a rotation by a Gaussian angle about a uniformly random axis);
the random stream is not NumPy's, so the noise of a given frame differs from the core's.
"""

from __future__ import annotations

import math

import torch

from aimbot.errors import fail
from aimbot.style import Jitter
from aimbot.torch.geometry import axis_angle_to_matrix, invert_rigid, rigid_transform

_MASK32 = 0xFFFFFFFF


def _times(x: torch.Tensor, constant: int) -> torch.Tensor:
    """``x * constant mod 2**32`` for ``x`` in ``[0, 2**32)`` (int64) without signed overflow."""
    low = (x & 0xFFFF) * constant
    high = (((x >> 16) * constant) & 0xFFFF) << 16
    return (low + high) & _MASK32


def _mix(x: torch.Tensor) -> torch.Tensor:
    """A 32-bit integer hash (the "lowbias32" finaliser) of int64 tensors holding values in ``[0, 2**32)``."""
    x = x ^ (x >> 16)
    x = _times(x, 0x7FEB352D)
    x = x ^ (x >> 15)
    x = _times(x, 0x846CA68B)
    return x ^ (x >> 16)


def sample_keys(values: torch.Tensor, extra: torch.Tensor | None = None) -> torch.Tensor:
    """``(B,)`` int64 keys in ``[0, 2**32)`` from the bit patterns of each sample's ``values`` ``(B, D)``.

    The values are rounded to float32 first, so float64 and float32 copies of the same stored pose give
    the same key. ``extra`` ``(B,)`` integers (a frame index, an epoch) are mixed in when given.
    """
    bits = (
        values.reshape(values.shape[0], -1).to(torch.float32).contiguous().view(torch.int32).to(torch.int64) & _MASK32
    )
    salt = torch.arange(1, bits.shape[1] + 1, device=values.device, dtype=torch.int64) * 0x9E3779B9 & _MASK32
    key = _mix(_mix(bits ^ salt).sum(1) & _MASK32)
    if extra is not None:
        key = _mix(key ^ (extra.to(device=values.device, dtype=torch.int64) & _MASK32))
    return key


def _normals(keys: torch.Tensor, seed: int, count: int, dtype: torch.dtype) -> torch.Tensor:
    """``(B, count)`` standard normal draws per key (Box-Muller on hashed counters)."""
    pairs = (count + 1) // 2
    counters = torch.arange(2 * pairs, device=keys.device, dtype=torch.int64)
    state = _mix((keys[:, None] ^ (seed & _MASK32)) & _MASK32)
    bits = _mix((state + counters * 0x9E3779B9) & _MASK32)
    uniform = ((bits >> 8).to(dtype) + 0.5) * 2.0**-24  # in (0, 1)
    radius = torch.sqrt(-2.0 * torch.log(uniform[:, 0::2]))
    angle = 2.0 * math.pi * uniform[:, 1::2]
    return torch.cat([radius * torch.cos(angle), radius * torch.sin(angle)], dim=1)[:, :count]


def jittered(
    world_from_ee: torch.Tensor, jitter: Jitter, keys: torch.Tensor, cam_from_world: torch.Tensor | None = None
) -> torch.Tensor:
    """End-effector poses ``(B, 4, 4)`` misaligned by ``jitter``, the noise drawn from each sample's key.

    Convention:
        ``world_from_ee`` ``(B, 4, 4)`` rigid, metres. ``jitter.frame == "ee"``: the position moves by
        Gaussian noise of ``jitter.position_std_m`` per axis and the rotation is pre-multiplied by a
        rotation of a Gaussian angle (``jitter.rotation_std_deg``) about a random axis, as
        :func:`aimbot.render.jittered` does. ``"camera"``: that noise is a camera-frame error ``D`` of
        each view's ``cam_from_world`` ``(B, 4, 4)`` (whose values join the key, so every camera has its
        own error) and the pose becomes ``world_from_cam @ D @ cam_from_world @ world_from_ee``.

    Args:
        keys: ``(B,)`` per-sample keys (:func:`sample_keys`).
        cam_from_world: each view's camera, needed by ``frame="camera"``.
    """
    if jitter.frame == "camera":
        if cam_from_world is None:
            raise fail("cam_from_world", "is needed by Jitter(frame='camera')", "pass each view's camera pose")
        keys = sample_keys(cam_from_world[:, :3, :], keys)
    noise = _normals(keys, jitter.seed, 7, world_from_ee.dtype)
    axis = noise[:, :3] / torch.linalg.vector_norm(noise[:, :3], dim=1, keepdim=True)
    turn = axis_angle_to_matrix(axis * (math.radians(jitter.rotation_std_deg) * noise[:, 3:4]))
    shift = jitter.position_std_m * noise[:, 4:7]
    if jitter.frame == "ee":
        return rigid_transform(turn @ world_from_ee[:, :3, :3], world_from_ee[:, :3, 3] + shift)
    assert cam_from_world is not None
    return invert_rigid(cam_from_world) @ rigid_transform(turn, shift) @ cam_from_world @ world_from_ee
