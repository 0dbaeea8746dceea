"""Calibration noise on tensors: Jitter(frame="camera") moves each camera's extrinsics, seeded per sample."""

from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="needs the torch extra: pip install 'aimbot[torch]'")

import aimbot  # noqa: E402
from aimbot import Jitter, euler_to_matrix, rigid_transform, synthetic  # noqa: E402
from aimbot.torch import CameraBatch, EndEffectorBatch, jittered, render, sample_keys  # noqa: E402

NOISE = Jitter(position_std_m=0.01, rotation_std_deg=1.0, seed=2, frame="camera")


def poses(count, seed):
    rng = np.random.default_rng(seed)
    rotations = euler_to_matrix(rng.uniform(-np.pi, np.pi, (count, 3)))
    return torch.from_numpy(rigid_transform(rotations, rng.uniform(-0.5, 0.5, (count, 3))))


def test_camera_noise_is_a_camera_frame_error_of_the_stated_spread_per_camera():
    ee, cameras = poses(4000, 0), poses(4000, 1)
    keys = sample_keys(ee[:, :3, :])
    moved = jittered(ee, NOISE, keys, cameras)
    errors = cameras @ moved @ torch.linalg.inv(ee) @ torch.linalg.inv(cameras)  # D, camera frame
    rotation = errors[:, :3, :3]
    identity = torch.eye(3, dtype=ee.dtype).expand_as(rotation)
    assert torch.allclose(rotation @ rotation.transpose(1, 2), identity, atol=1e-9)
    np.testing.assert_allclose(errors[:, :3, 3].std(dim=0).numpy(), 0.01, rtol=0.1)
    angles = torch.rad2deg(torch.arccos(((rotation.diagonal(dim1=1, dim2=2).sum(1) - 1) / 2).clamp(-1, 1)))
    assert float(angles.mean()) == pytest.approx(np.sqrt(2 / np.pi), rel=0.1)
    assert torch.equal(moved, jittered(ee, NOISE, keys, cameras))
    other = jittered(ee, NOISE, keys, poses(4000, 2))  # the same samples seen by other cameras
    assert not torch.allclose(other, moved)
    with pytest.raises(aimbot.InputError, match="cam_from_world"):
        jittered(ee, NOISE, keys)


def test_render_with_camera_noise_draws_the_jittered_pose():
    camera = synthetic.fixed_camera(64, 64)
    rgb, depth = synthetic.Scene().render(camera)
    ee = synthetic.gripper_pose()
    images = torch.from_numpy(np.stack([rgb, rgb]))
    depths = torch.from_numpy(np.stack([depth, depth]))
    pose = torch.from_numpy(np.stack([ee.world_from_ee] * 2))
    cam = torch.from_numpy(np.stack([camera.cam_from_world] * 2))
    K = torch.from_numpy(camera.K)
    keys = torch.tensor([5, 6])
    style = replace(aimbot.DEFAULT_STYLE, jitter=NOISE)
    noisy = render(
        images,
        depths,
        CameraBatch(K, cam),
        EndEffectorBatch(pose, True),
        style=style,
        jitter_keys=keys,
        dtype=torch.float64,
    )
    moved = jittered(pose, NOISE, keys, cam)
    expected = render(
        images,
        depths,
        CameraBatch(K, cam),
        EndEffectorBatch(moved, True),
        style=aimbot.DEFAULT_STYLE,
        dtype=torch.float64,
    )
    assert torch.equal(noisy, expected)
    assert not torch.equal(noisy[0], noisy[1])  # two samples, two errors
