"""The spec's joint form: the end-effector pose by forward kinematics from joint angles (``[end_effector]
joints``, ``robot``, ``link_from_ee``), a wrist camera posed from it through ``ee_from_cam``."""

import numpy as np
import pytest

import aimbot
from aimbot import synthetic
from aimbot.datasets.episode import Episode
from aimbot.datasets.job import augment_columns
from aimbot.datasets.spec import SpecError, check_spec, episode_inputs, parse_spec
from aimbot.robot.kinematics import FRANKA_HAND_TCP, panda_forward_kinematics

H, W, T = 60, 80, 4
# A Panda configuration whose hand points down, and small moves of it frame by frame.
HOME = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785])


def joint_episode(height=H, width=W, frames=T, start=0):
    """A joint-only episode of the synthetic scene: the Panda's base placed so that its Franka Hand TCP sits above
    the box; a fixed and a wrist camera; per frame the 7 joint angles, the gripper width, and nothing else.
    ``start``: the first frame's step along the episode's joint motion. Returns the episode, the fixed camera,
    the TCP poses ``(frames, 4, 4)`` and the base pose."""
    target = synthetic.gripper_pose(position=(0.04, -0.1, 0.22), is_open=True).world_from_ee
    world_from_base = target @ np.linalg.inv(panda_forward_kinematics(HOME, hand=FRANKA_HAND_TCP))
    joints = HOME + np.outer(start + np.arange(frames), [0.03, 0.02, 0.0, 0.02, 0.0, -0.02, 0.05])
    poses = panda_forward_kinematics(joints, hand=FRANKA_HAND_TCP, world_from_base=world_from_base)
    scene, fixed = synthetic.Scene(), synthetic.fixed_camera(width, height)
    rgbs, depths, wrgbs, wdepths = [], [], [], []
    for pose in poses:
        ee = aimbot.EndEffector.from_rotation_matrix(pose[:3, 3], pose[:3, :3], True)
        rgb, depth = scene.render(fixed)
        wrgb, wdepth = scene.render(synthetic.wrist_camera(ee, width, height))
        rgbs.append(rgb), depths.append(depth), wrgbs.append(wrgb), wdepths.append(wdepth)
    columns = {
        "front": np.stack(rgbs),
        "front_depth": np.stack(depths),
        "wrist": np.stack(wrgbs),
        "wrist_depth": np.stack(wdepths),
        "observation.state": np.concatenate([joints, np.full((frames, 1), 0.08)], axis=1),
    }
    return Episode(0, columns), fixed, poses, world_from_base


def spec_document_for(fixed, world_from_base, **end_effector):
    ee = {
        "joints": "observation.state[0:7]",
        "robot": "panda",
        "link_from_ee": FRANKA_HAND_TCP.flange_from_ee().tolist(),
        "world_from_base": world_from_base.tolist(),
    }
    return {
        "cameras": {
            "front": {"rgb": "front", "depth": "front_depth", "K": fixed.K.tolist(),
                      "cam_from_world": fixed.cam_from_world.tolist()},
            "wrist": {"rgb": "wrist", "depth": "wrist_depth", "kind": "wrist",
                      "K": synthetic.intrinsics_from_fov(70.0, W, H).tolist(),
                      "ee_from_cam": synthetic.EE_FROM_WRIST_CAM.tolist()},
        },
        "end_effector": {**ee, **end_effector},
        "gripper": {"key": "observation.state[7]", "threshold": 0.04},
    }  # fmt: skip


def features_of(episode):
    from aimbot.datasets.episode import FeatureInfo
    from aimbot.datasets.hdf5 import classify

    return {
        k: FeatureInfo(str(v.dtype), tuple(v.shape[1:]), classify(k, v.dtype, tuple(v.shape[1:])))  # type: ignore[arg-type]
        for k, v in episode.columns.items()
    }


def test_joints_give_the_end_effector_and_the_wrist_camera():
    episode, fixed, poses, world_from_base = joint_episode()
    spec = parse_spec(spec_document_for(fixed, world_from_base))
    assert check_spec(spec, features_of(episode)) == []
    cameras, ee = episode_inputs(spec, episode)
    np.testing.assert_allclose(ee.world_from_ee, poses, atol=1e-12)
    wrist = cameras["wrist"].camera
    np.testing.assert_allclose(wrist.cam_from_world, np.linalg.inv(poses @ synthetic.EE_FROM_WRIST_CAM), atol=1e-9)
    # The cue lands where the end effector projects: the fixed view's dot is drawn at the projected TCP.
    raw = episode.columns["front"].copy(), episode.columns["wrist"].copy()
    drawn = augment_columns(episode, spec, aimbot.PRESETS["default"])
    uv, _ = fixed.project(poses[:, :3, 3])
    for t in range(T):
        col, row = (int(round(float(c))) for c in uv[t])
        assert 0 <= col < W and 0 <= row < H
        assert np.any(drawn["front"][t, row, col] != raw[0][t, row, col])
        result = aimbot.trace(cameras["front"].depth[t], fixed, aimbot.EndEffector.from_rotation_matrix(
            poses[t, :3, 3], poses[t, :3, :3], True))  # fmt: skip
        np.testing.assert_allclose(result.start_uv, uv[t], atol=1e-6)
    # The wrist reticle is drawn too (the gripper points at the box below it).
    assert np.any(drawn["wrist"] != raw[1])


def test_joint_form_requires_robot_and_tool_offset_and_rejects_mixed_forms():
    episode, fixed, _, world_from_base = joint_episode()
    document = spec_document_for(fixed, world_from_base)
    del document["end_effector"]["link_from_ee"]
    with pytest.raises(SpecError, match=r"end_effector\.link_from_ee is missing; state the tool-centre offset"):
        parse_spec(document)
    document = spec_document_for(fixed, world_from_base)
    del document["end_effector"]["robot"]
    with pytest.raises(SpecError, match=r"end_effector\.robot is missing"):
        parse_spec(document)
    with pytest.raises(SpecError, match=r"gives joints and position"):
        parse_spec(spec_document_for(fixed, world_from_base, position="observation.state[0:3]"))
    wrong = parse_spec(spec_document_for(fixed, world_from_base, joints="observation.state[0:6]"))
    assert check_spec(wrong, features_of(episode)) == [
        "end_effector.joints: 'observation.state[0:6]' has per-frame shape (6,), expected (7,)"
    ]
    unknown = parse_spec(spec_document_for(fixed, world_from_base, robot="robosuite:NoSuchArm"))
    assert (
        check_spec(unknown, features_of(episode))[0].startswith(
            "end_effector.robot: robosuite ships no robot 'NoSuchArm'"
        )
        or "needs robosuite" in check_spec(unknown, features_of(episode))[0]
    )
