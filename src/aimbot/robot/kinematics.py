"""Franka Emika Panda forward kinematics from 7 joint angles.

For logs that store only joint states (as the paper's released real-robot samples do), the end-effector
pose that AimBot needs is recomputed here from the published kinematic parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from aimbot.errors import fail

# Craig-convention (modified) DH parameters of the Panda, one row per joint: (a_{i-1} [m], d_i [m],
# alpha_{i-1} [rad]), from Franka's "Robot and interface specifications".
PANDA_DH = np.array(
    [
        [0.0, 0.333, 0.0],
        [0.0, 0.0, -np.pi / 2],
        [0.0, 0.316, np.pi / 2],
        [0.0825, 0.0, np.pi / 2],
        [-0.0825, 0.384, -np.pi / 2],
        [0.0, 0.0, np.pi / 2],
        [0.088, 0.0, np.pi / 2],
    ]
)
# Joint limits in radians, (7, 2) lower/upper, from the same specification.
PANDA_JOINT_LIMITS = np.array(
    [
        [-2.8973, 2.8973],
        [-1.7628, 1.7628],
        [-2.8973, 2.8973],
        [-3.0718, -0.0698],
        [-2.8973, 2.8973],
        [-0.0175, 3.7525],
        [-2.8973, 2.8973],
    ]
)
FLANGE_OFFSET_M = 0.107


@dataclass(frozen=True)
class HandOffset:
    """The end-effector frame relative to the flange: a shift along the flange z axis and a turn about it.

    Convention: ``flange_from_ee = Trans(0, 0, z_m) @ RotZ(yaw_rad)``; metres and radians.
    """

    z_m: float
    yaw_rad: float

    def flange_from_ee(self) -> np.ndarray:
        """The ``(4, 4)`` rigid transform ``flange_from_ee``."""
        c, s = np.cos(self.yaw_rad), np.sin(self.yaw_rad)
        out = np.eye(4)
        out[:2, :2] = [[c, -s], [s, c]]
        out[2, 3] = self.z_m
        return out


# robosuite 1.5's Panda ``gripper0_right_grip_site``: hand body turned -45 deg about the flange z axis,
# the gripper model another -90 deg, the grip site 0.0965 m out from the flange (z points out of the hand).
ROBOSUITE_GRIP_SITE = HandOffset(z_m=0.0965, yaw_rad=-3.0 * np.pi / 4.0)
# Franka Hand's default TCP (between the fingertips) as libfranka reports ``O_T_EE``: 0.1034 m, -45 deg.
FRANKA_HAND_TCP = HandOffset(z_m=0.1034, yaw_rad=-np.pi / 4.0)
# The bare flange (no hand).
FLANGE = HandOffset(z_m=0.0, yaw_rad=0.0)


def _dh_transforms(theta: np.ndarray, a: np.ndarray, d: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Craig DH link transforms ``RotX(alpha) TransX(a) RotZ(theta) TransZ(d)``.

    ``theta`` ``(B, J)``, ``a, d, alpha`` ``(J,)``; returns ``(B, J, 4, 4)``.
    """
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    out = np.zeros(theta.shape + (4, 4))
    out[..., 0, 0] = ct
    out[..., 0, 1] = -st
    out[..., 0, 3] = a
    out[..., 1, 0] = st * ca
    out[..., 1, 1] = ct * ca
    out[..., 1, 2] = -sa
    out[..., 1, 3] = -d * sa
    out[..., 2, 0] = st * sa
    out[..., 2, 1] = ct * sa
    out[..., 2, 2] = ca
    out[..., 2, 3] = d * ca
    out[..., 3, 3] = 1.0
    return out


def panda_forward_kinematics(
    joints: np.ndarray,
    *,
    hand: HandOffset = ROBOSUITE_GRIP_SITE,
    world_from_base: np.ndarray | None = None,
    flange_offset_m: float = FLANGE_OFFSET_M,
    check_limits: bool = False,
) -> np.ndarray:
    """End-effector pose ``world_from_ee`` of a Franka Panda from its 7 joint angles.

    Args:
        joints: joint angles in radians, ``(7,)`` or a batch ``(B, 7)``.
        hand: the end-effector frame relative to the flange; the default matches robosuite's Panda
            grip site, :data:`FRANKA_HAND_TCP` is Franka's own default TCP, :data:`FLANGE` the flange.
        world_from_base: ``(4, 4)`` pose of the robot base (link 0) in the world; identity when None
            (the world is the base frame, as for poses logged by the robot itself).
        flange_offset_m: distance from joint 7's frame to the flange along its z axis (0.107 m).
        check_limits: raise :class:`aimbot.InputError` when a joint lies outside
            :data:`PANDA_JOINT_LIMITS`.

    Returns:
        ``world_from_ee``: ``(4, 4)`` for ``(7,)`` input, ``(B, 4, 4)`` for ``(B, 7)``.

    Convention:
        Craig (modified) DH parameters :data:`PANDA_DH`, link transform
        ``RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(q_i) TransZ(d_i)``; ``base_from_flange`` is the product of
        the 7 link transforms and ``TransZ(flange_offset_m)``; ``world_from_ee = world_from_base @
        base_from_flange @ hand.flange_from_ee()``. The end-effector points along its +z axis.
        Metres and radians.
    """
    q = np.asarray(joints, dtype=np.float64)
    single = q.ndim == 1
    if q.ndim not in (1, 2) or q.shape[-1] != 7:
        raise fail("joints", f"shape {q.shape} is not (7,) or (B, 7)", "pass the 7 Panda joint angles in radians")
    if not np.all(np.isfinite(q)):
        raise fail("joints", "contains NaN or inf", "pass finite joint angles in radians")
    q = q.reshape(-1, 7)
    if check_limits:
        low, high = PANDA_JOINT_LIMITS[:, 0], PANDA_JOINT_LIMITS[:, 1]
        bad = np.argwhere((q < low - 1e-9) | (q > high + 1e-9))
        if bad.size:
            row, j = bad[0]
            raise fail(
                "joints",
                f"joint {j + 1} of row {row} is {q[row, j]:.4f} rad, outside [{low[j]}, {high[j]}]",
                "check the units (radians) and the joint order (joint 1 first)",
            )
    links = _dh_transforms(q, PANDA_DH[:, 0], PANDA_DH[:, 1], PANDA_DH[:, 2])
    pose = links[:, 0]
    for i in range(1, 7):
        pose = pose @ links[:, i]
    flange = np.eye(4)
    flange[2, 3] = flange_offset_m
    pose = pose @ (flange @ hand.flange_from_ee())
    if world_from_base is not None:
        base = np.asarray(world_from_base, dtype=np.float64)
        if base.shape != (4, 4):
            raise fail("world_from_base", f"shape {base.shape} is not (4, 4)", "pass a 4x4 rigid transform")
        pose = base @ pose
    return pose[0] if single else pose
