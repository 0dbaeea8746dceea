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


# ---------------------------------------------------------------------------------------------- any arm, by name


def _robosuite_reference(robot: str, count: int, seed: int):
    """Random joint vectors within robosuite's limits, and robosuite's own end-effector observation for each
    (``robot0_eef_pos`` / ``robot0_eef_quat`` after setting the joints and running forward), with the base pose."""
    pytest.importorskip("robosuite", reason="robosuite (extra 'sim') provides the reference robot models")
    import robosuite

    import aimbot

    env = robosuite.make("Lift", robots=robot, use_camera_obs=False, has_offscreen_renderer=False, ignore_done=True)
    try:
        env.reset()
        sim, arm = env.sim, env.robots[0]
        ids = [sim.model.joint_name2id(name) for name in arm.robot_model.joints]
        limits = np.clip(sim.model.jnt_range[ids], -np.pi, np.pi)  # unlimited joints report (0, 0)
        limits[limits[:, 0] == limits[:, 1]] = (-np.pi, np.pi)
        joints = np.random.default_rng(seed).uniform(limits[:, 0], limits[:, 1], size=(count, len(ids)))
        root = sim.model.body_name2id(arm.robot_model.root_body)
        expected, sites = [], []
        for q in joints:
            sim.data.qpos[[sim.model.jnt_qposadr[i] for i in ids]] = q
            sim.forward()
            obs = env._get_observations(force_update=True)
            expected.append(_pose(obs["robot0_eef_pos"], aimbot.quat_to_matrix(obs["robot0_eef_quat"], order="xyzw")))
            sites.append(_pose(obs["robot0_eef_pos"], aimbot.quat_to_matrix(obs["robot0_eef_quat_site"], order="xyzw")))
        world_from_base = _pose(sim.data.body_xpos[root], sim.data.body_xmat[root])
    finally:
        env.close()
    return joints, np.stack(expected), np.stack(sites), world_from_base


@pytest.mark.parametrize("robot", ["Panda", "UR5e"])
def test_robosuite_model_matches_robosuite_end_effector(robot):
    from aimbot.robot.kinematics import joint_forward_kinematics, kinematic_model

    joints, expected, _, world_from_base = _robosuite_reference(robot, 25, seed=3)
    assert np.abs(world_from_base[:3, 3]).max() > 0.1  # the base is not at the world origin: it is applied
    model = kinematic_model(f"robosuite:{robot}")
    assert len(model.joint_names) == joints.shape[1]
    got = joint_forward_kinematics(model, joints, np.eye(4), world_from_base)
    np.testing.assert_allclose(got[:, :3, 3], expected[:, :3, 3], atol=1e-9)
    np.testing.assert_allclose(got[:, :3, :3], expected[:, :3, :3], atol=1e-9)


def test_builtin_panda_and_panda_urdf_match_robosuite_grip_site():
    """The built-in Panda (DH) and robosuite's Panda URDF through pinocchio, each with the grip-site offset stated
    as ``link_from_ee``, against robosuite's grip site (``robot0_eef_pos``, ``robot0_eef_quat_site``)."""
    pytest.importorskip("pinocchio", reason="pinocchio (PyPI 'pin', extra 'urdf') reads URDF robots")
    from pathlib import Path

    import robosuite

    from aimbot.robot.kinematics import joint_forward_kinematics, kinematic_model

    joints, _, sites, world_from_base = _robosuite_reference("Panda", 20, seed=5)
    urdf = Path(robosuite.__file__).parent / "models/assets/bullet_data/panda_description/urdf/panda_arm.urdf"
    grip = ROBOSUITE_GRIP_SITE.flange_from_ee()
    for model in (kinematic_model("panda"), kinematic_model(f"urdf:{urdf}", link="panda_link8")):
        got = joint_forward_kinematics(model, joints, grip, world_from_base)
        np.testing.assert_allclose(got[:, :3, 3], sites[:, :3, 3], atol=1e-6)
        for pose, ref in zip(got, sites, strict=True):
            assert _angle_deg(pose[:3, :3], ref[:3, :3]) < 0.05  # ROBOSUITE_GRIP_SITE's yaw is Franka's nominal one


def test_kinematic_model_errors_name_the_entry():
    from aimbot.robot.kinematics import kinematic_model

    with pytest.raises(InputError, match=r"^robot: is 'pandas'; use one of"):
        kinematic_model("pandas")
    with pytest.raises(InputError, match=r"^link: is for URDF robots"):
        kinematic_model("panda", link="tool0")
    with pytest.raises(InputError, match=r"^link: a URDF robot .* needs the end link named"):
        kinematic_model("urdf:/nonexistent/arm.urdf")
    with pytest.raises(InputError, match=r"^joints: per-frame shape \(6,\) does not fit panda's 7 joints"):
        kinematic_model("panda").base_from_link(np.zeros((2, 6)))
