"""Franka Panda forward kinematics against the Panda model that robosuite ships (MuJoCo)."""

import numpy as np
import pytest

from aimbot.errors import InputError
from aimbot.robot.kinematics import (
    FLANGE,
    PANDA_JOINT_LIMITS,
    ROBOSUITE_GRIP_SITE,
    panda_forward_kinematics,
)


@pytest.fixture(scope="module")
def panda_sim():
    pytest.importorskip("robosuite", reason="robosuite (extra 'sim') provides the reference Panda model")
    mujoco = pytest.importorskip("mujoco", reason="mujoco runs the reference Panda model")
    import robosuite

    env = robosuite.make("Lift", robots="Panda", use_camera_obs=False, has_offscreen_renderer=False, ignore_done=True)
    model, data = env.sim.model._model, env.sim.data._data
    joint_ids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, f"robot0_joint{i}") for i in range(1, 8)]
    site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, "gripper0_right_grip_site")
    base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "robot0_link0")
    yield mujoco, model, data, joint_ids, site, base
    env.close()


def _pose(xpos: np.ndarray, xmat: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = xmat.reshape(3, 3)
    out[:3, 3] = xpos
    return out


def _angle_deg(r_a: np.ndarray, r_b: np.ndarray) -> float:
    cos = (np.trace(r_a.T @ r_b) - 1.0) / 2.0
    return float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def test_grip_site_matches_robosuite_panda(panda_sim):
    mujoco, model, data, joint_ids, site, base = panda_sim
    limits = model.jnt_range[joint_ids]
    np.testing.assert_allclose(limits, PANDA_JOINT_LIMITS, atol=1e-4)
    rng = np.random.default_rng(7)
    joints = rng.uniform(limits[:, 0], limits[:, 1], size=(40, 7))
    expected = []
    world_from_base = None
    for q in joints:
        for j, value in zip(joint_ids, q, strict=True):
            data.qpos[model.jnt_qposadr[j]] = value
        mujoco.mj_forward(model, data)
        expected.append(_pose(data.site_xpos[site], data.site_xmat[site]))
        world_from_base = _pose(data.xpos[base], data.xmat[base])
    assert world_from_base is not None and np.abs(world_from_base[:3, 3]).max() > 0.1  # a real base offset
    got = panda_forward_kinematics(joints, world_from_base=world_from_base)
    assert got.shape == (40, 4, 4)
    for pose, ref in zip(got, expected, strict=True):
        assert np.linalg.norm(pose[:3, 3] - ref[:3, 3]) < 1e-3
        assert _angle_deg(pose[:3, :3], ref[:3, :3]) < 0.5
    # The single-vector call gives the same as the batch.
    np.testing.assert_allclose(panda_forward_kinematics(joints[3], world_from_base=world_from_base), got[3])


def test_zero_pose_known_geometry():
    # All joints at zero: the arm is folded; flange at x = 0.088, z = 0.333 + 0.316 + 0.384 - 0.107.
    pose = panda_forward_kinematics(np.zeros(7), hand=FLANGE)
    np.testing.assert_allclose(pose[:3, 3], [0.088, 0.0, 0.333 + 0.316 + 0.384 - 0.107], atol=1e-12)
    np.testing.assert_allclose(pose[:3, 2], [0.0, 0.0, -1.0], atol=1e-12)  # flange points down
    grip = panda_forward_kinematics(np.zeros(7))
    np.testing.assert_allclose(grip[:3, 3], pose[:3, 3] - [0.0, 0.0, ROBOSUITE_GRIP_SITE.z_m], atol=1e-12)


def test_rejects_bad_joints():
    with pytest.raises(InputError, match="joints"):
        panda_forward_kinematics(np.zeros(6))
    with pytest.raises(InputError, match="joint 4"):
        panda_forward_kinematics(np.zeros(7), check_limits=True)
