"""Franka Emika Panda forward kinematics from 7 joint angles.

For logs that store only joint states (as the paper's released real-robot samples do), the end-effector
pose that AimBot needs is recomputed here from the published kinematic parameters.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from aimbot.errors import fail
from aimbot.geometry import rigid_transform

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


# ----------------------------------------------------------------------------------------------
# any arm: a kinematic model by name, for datasets that record joint angles only

#: The model names :func:`kinematic_model` takes, as written in a spec's ``robot`` entry.
ROBOT_MODEL_FORMS = ('"panda"', '"robosuite:<Robot>" (e.g. "robosuite:UR5e")', '"urdf:<path.urdf>"')


@dataclass(frozen=True, eq=False)
class KinematicModel:
    """An arm's forward kinematics: joint angles -> the pose of its end link in its base frame.

    Attributes:
        name: the model as named in a spec (``"panda"``, ``"robosuite:UR5e"``, ``"urdf:arm.urdf"``).
        joint_names: the arm joints in the order the joint vector lists them.
        end_link: what the end-link frame is (the flange, robosuite's end-effector, a URDF link).
        forward: ``(B, J)`` radians (metres for prismatic joints) -> ``(B, 4, 4)`` ``base_from_link``.
    """

    name: str
    joint_names: tuple[str, ...]
    end_link: str
    forward: Any

    def base_from_link(self, joints: np.ndarray) -> np.ndarray:
        """``base_from_link`` ``(B, 4, 4)`` of joint vectors ``(B, J)``; raises naming ``joints`` on a wrong shape.

        Convention: metres and radians; the base is the model's root frame (link 0 / the root body).
        """
        q = np.asarray(joints, dtype=np.float64)
        if q.ndim != 2 or q.shape[1] != len(self.joint_names):
            raise fail(
                "joints",
                f"per-frame shape {q.shape[1:]} does not fit {self.name}'s {len(self.joint_names)} joints "
                f"({', '.join(self.joint_names)})",
                f'slice the joint columns in that order, e.g. joints = "observation.state[0:{len(self.joint_names)}]"',
            )
        if not np.all(np.isfinite(q)):
            raise fail("joints", "contains NaN or inf", "pass finite joint angles in radians")
        return np.asarray(self.forward(q), dtype=np.float64)


def _panda_model() -> KinematicModel:
    return KinematicModel(
        name="panda",
        joint_names=tuple(f"joint{i}" for i in range(1, 8)),
        end_link="the Panda flange (Franka's published DH parameters, 0.107 m past joint 7)",
        forward=lambda q: panda_forward_kinematics(q, hand=FLANGE),
    )


def _robosuite_model(robot: str) -> KinematicModel:
    """robosuite's MJCF of ``robot`` with its default gripper, run by MuJoCo (extra ``sim``)."""
    try:
        import mujoco
        import robosuite.models.robots as robots
        from robosuite.models.grippers import gripper_factory
    except ImportError as e:
        raise fail("robot", f"robosuite:{robot} needs robosuite and mujoco ({e})", 'pip install "aimbot[sim]"') from e
    known = sorted(n for n in getattr(robots, "__all__", dir(robots)) if n[:1].isupper() and not n.endswith("Model"))
    arm_class = getattr(robots, robot, None)
    if not isinstance(arm_class, type):
        raise fail("robot", f"robosuite ships no robot {robot!r}", f"use one of {', '.join(known)}")
    arm = arm_class()
    grippers = getattr(arm, "default_gripper", {}) or {}
    if len(grippers) != 1:
        raise fail(
            "robot", f"robosuite:{robot} has {len(grippers)} arms", "name a single-arm robot (UR5e, Kinova3 ...)"
        )
    arm_name, gripper = next(iter(grippers.items()))
    arm.add_gripper(gripper_factory(gripper, idn=f"0_{arm_name}"))
    model = arm.get_model(mode="mujoco")
    data = mujoco.MjData(model)
    joints = [name for name in arm.joints]
    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name) for name in joints]
    addresses = model.jnt_qposadr[joint_ids]
    # robosuite's robot0_eef_pos is the gripper's grip site, robot0_eef_quat the arm's hand body (robosuite
    # 1.5 keeps that body orientation for robosuite <= 1.4 datasets): this frame is that pair.
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, f"gripper0_{arm_name}_grip_site")
    hand = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, arm.eef_name[arm_name])
    root = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, arm.root_body)

    def forward(q: np.ndarray) -> np.ndarray:
        out = np.empty((len(q), 4, 4))
        for row, values in enumerate(q):
            data.qpos[addresses] = values
            mujoco.mj_kinematics(model, data)
            world_from_root = rigid_transform(data.xmat[root].reshape(3, 3), data.xpos[root])
            world_from_link = rigid_transform(data.xmat[hand].reshape(3, 3), data.site_xpos[site])
            out[row] = np.linalg.inv(world_from_root) @ world_from_link
        return out

    return KinematicModel(
        name=f"robosuite:{robot}",
        joint_names=tuple(joints),
        end_link=f"robosuite's end effector of {robot} + {gripper} (robot0_eef_pos: grip site; robot0_eef_quat: "
        f"{arm.eef_name[arm_name]} body)",
        forward=forward,
    )


def _urdf_model(path: Path, link: str | None) -> KinematicModel:
    """A URDF's kinematic tree through pinocchio (PyPI ``pin``, extra ``urdf``)."""
    if link is None:
        raise fail(
            "link", f"a URDF robot ({path}) needs the end link named", 'add link = "<the URDF link>" (e.g. "tool0")'
        )
    if not path.is_file():
        raise fail("robot", f"URDF file {path} not found", "give the path relative to the spec file")
    try:
        import pinocchio
    except ImportError as e:
        raise fail("robot", f"a URDF robot needs pinocchio ({e})", 'pip install "aimbot[urdf]"') from e
    try:
        model = pinocchio.buildModelFromUrdf(str(path))
    except (RuntimeError, ValueError) as e:
        raise fail("robot", f"{path} is not a URDF pinocchio can read ({e})", "check the file") from e
    if not model.existFrame(link):
        frames = sorted({frame.name for frame in model.frames if frame.name not in ("universe", "root_joint")})
        raise fail("link", f"{path} has no link {link!r}", f"use one of {', '.join(frames)}")
    frame = model.getFrameId(link)
    data = model.createData()
    joints = tuple(name for name in model.names[1:])
    if model.nq != len(joints):
        raise fail(
            "robot", f"{path} has joints with several coordinates (nq {model.nq})", "use revolute or prismatic joints"
        )

    def forward(q: np.ndarray) -> np.ndarray:
        out = np.empty((len(q), 4, 4))
        for row, values in enumerate(q):
            pinocchio.framesForwardKinematics(model, data, values)
            out[row] = data.oMf[frame].homogeneous
        return out

    return KinematicModel(name=f"urdf:{path}", joint_names=joints, end_link=f"URDF link {link!r}", forward=forward)


@functools.lru_cache(maxsize=8)  # a robosuite model takes seconds to build; every episode of a job reuses it
def kinematic_model(robot: str, *, link: str | None = None, base: Path | None = None) -> KinematicModel:
    """The kinematic model named ``robot`` (:data:`ROBOT_MODEL_FORMS`), built once per process.

    Args:
        robot: ``"panda"`` (built in, Franka's DH parameters; end link: the flange), ``"robosuite:<Robot>"``
            (robosuite's MJCF with its default gripper, through MuJoCo; end link: the frame robosuite reports as
            ``robot0_eef_pos`` / ``robot0_eef_quat``) or ``"urdf:<path>"`` (pinocchio; end link: ``link``).
        link: the URDF link whose pose is computed (URDF models only).
        base: folder a relative URDF path is relative to (the spec file's).

    Raises:
        aimbot.InputError: naming ``robot`` or ``link`` for an unknown model, a missing library or link.
    """
    if link is not None and not robot.startswith("urdf:"):
        raise fail("link", f"is for URDF robots, not {robot!r}", "remove link (the end link of this model is fixed)")
    if robot == "panda":
        return _panda_model()
    if robot.startswith("robosuite:"):
        return _robosuite_model(robot[len("robosuite:") :])
    if robot.startswith("urdf:"):
        path = Path(robot[len("urdf:") :])
        return _urdf_model(path if path.is_absolute() or base is None else base / path, link)
    raise fail("robot", f"is {robot!r}", f"use one of {', '.join(ROBOT_MODEL_FORMS)}")


def joint_forward_kinematics(
    model: KinematicModel,
    joints: np.ndarray,
    link_from_ee: np.ndarray,
    world_from_base: np.ndarray | None = None,
) -> np.ndarray:
    """End-effector poses ``world_from_ee`` ``(B, 4, 4)`` of joint vectors ``(B, J)``.

    Args:
        model: from :func:`kinematic_model`.
        joints: ``(B, J)`` in ``model.joint_names`` order, radians (metres for prismatic joints).
        link_from_ee: ``(4, 4)`` the end-effector (tool centre) frame in the model's end-link frame; its +z is
            where the gripper points. Identity when the end link already is the tool centre.
        world_from_base: ``(4, 4)`` the robot base in the world; None: the world is the base frame.

    Convention:
        ``world_from_ee = world_from_base @ base_from_link(joints) @ link_from_ee``; metres and radians.
    """
    offset = np.asarray(link_from_ee, dtype=np.float64)
    if offset.shape != (4, 4):
        raise fail(
            "link_from_ee", f"shape {offset.shape} is not (4, 4)", "give the tool-centre offset as a 4x4 transform"
        )
    pose = model.base_from_link(joints) @ offset
    if world_from_base is not None:
        pose = np.asarray(world_from_base, dtype=np.float64) @ pose
    return pose
