"""Rotations and rigid transforms on tensors, batched over leading axes (the numpy ones are in aimbot.geometry)."""

from __future__ import annotations

import torch

from aimbot.errors import fail
from aimbot.geometry import QUAT_ORDERS


def quat_to_matrix(quat: torch.Tensor, order: str = "xyzw") -> torch.Tensor:
    """Rotation matrices ``(*, 3, 3)`` from quaternions ``(*, 4)`` (normalised here).

    Convention:
        ``order`` is ``"xyzw"`` (robosuite, SciPy, ROS) or ``"wxyz"`` (MuJoCo); Hamilton product,
        the matrix rotates vectors of the moving frame into the fixed frame (``world_from_ee``).
    """
    if order not in QUAT_ORDERS:
        raise fail("quat_order", f"is {order!r}", 'use "xyzw" or "wxyz"')
    q = quat / torch.linalg.vector_norm(quat, dim=-1, keepdim=True)
    x, y, z, w = q.unbind(-1) if order == "xyzw" else q[..., [1, 2, 3, 0]].unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    ]  # fmt: skip
    return torch.stack(rows, dim=-1).reshape(*q.shape[:-1], 3, 3)


def axis_angle_to_matrix(rotvec: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(*, 3, 3)`` from axis-angle vectors ``(*, 3)`` (Rodrigues' formula).

    Convention:
        The vector's direction is the rotation axis, its norm the angle in radians (right-handed).
    """
    angle = torch.linalg.vector_norm(rotvec, dim=-1)
    axis = rotvec / torch.where(angle < 1e-12, 1.0, angle)[..., None]
    kx, ky, kz = axis.unbind(-1)
    zero = torch.zeros_like(kx)
    cross = torch.stack([zero, -kz, ky, kz, zero, -kx, -ky, kx, zero], dim=-1).reshape(*kx.shape, 3, 3)
    s = torch.sin(angle)[..., None, None]
    c = torch.cos(angle)[..., None, None]
    eye = torch.eye(3, dtype=rotvec.dtype, device=rotvec.device)
    return eye + s * cross + (1 - c) * (cross @ cross)


def rigid_transform(rotation: torch.Tensor, translation: torch.Tensor) -> torch.Tensor:
    """Stack rotations ``(*, 3, 3)`` and translations ``(*, 3)`` into ``(*, 4, 4)`` rigid transforms."""
    top = torch.cat([rotation, translation[..., :, None]], dim=-1)
    bottom = torch.zeros_like(top[..., :1, :])
    bottom[..., 0, 3] = 1
    return torch.cat([top, bottom], dim=-2)


def invert_rigid(transform: torch.Tensor) -> torch.Tensor:
    """Inverse of rigid transforms ``(*, 4, 4)``: ``b_from_a`` from ``a_from_b``."""
    rotation = transform[..., :3, :3].transpose(-1, -2)
    return rigid_transform(rotation, -(rotation @ transform[..., :3, 3:])[..., 0])
