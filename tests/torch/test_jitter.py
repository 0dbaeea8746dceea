"""The random control on tensors: seeded per sample, the same on every camera, the core's noise."""

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="needs the torch extra: pip install 'aimbot[torch]'")

from aimbot import PRESETS, Camera, EndEffector, Jitter, euler_to_matrix, rigid_transform  # noqa: E402
from aimbot.render import jittered as core_jittered  # noqa: E402
from aimbot.torch import jittered, sample_keys  # noqa: E402


def poses(count, seed=0):
    rng = np.random.default_rng(seed)
    rotations = euler_to_matrix(rng.uniform(-np.pi, np.pi, (count, 3)))
    return torch.from_numpy(rigid_transform(rotations, rng.uniform(-0.5, 0.5, (count, 3))))


def test_keys_depend_on_the_values_not_their_last_bits_or_batch():
    values = poses(64)[:, :3, :]
    keys = sample_keys(values)
    assert torch.equal(keys, sample_keys(torch.nextafter(values, torch.tensor(np.inf, dtype=values.dtype))))
    assert torch.equal(keys[10:20], sample_keys(values[10:20]))
    assert len(set(keys.tolist())) == 64
    assert not torch.equal(keys, sample_keys(values, extra=torch.arange(64)))


def test_a_sample_is_always_misaligned_the_same_way_and_the_seed_changes_it():
    pose = poses(16)
    keys = sample_keys(pose[:, :3, :])
    jitter = Jitter()
    once = jittered(pose, jitter, keys)
    assert torch.equal(once, jittered(pose, jitter, keys))
    assert torch.equal(once[3:5], jittered(pose[3:5], jitter, keys[3:5]))
    assert not torch.allclose(once, jittered(pose, Jitter(seed=1), keys))
    rotation = once[:, :3, :3]
    identity = torch.eye(3, dtype=rotation.dtype).expand_as(rotation)
    assert torch.allclose(rotation @ rotation.transpose(1, 2), identity, atol=1e-9)


def test_the_noise_has_the_core_distribution():
    count = 20000
    pose = poses(count, seed=2)
    jitter = Jitter(position_std_m=0.03, rotation_std_deg=15.0)
    out = jittered(pose, jitter, sample_keys(pose[:, :3, :]))
    shift = (out[:, :3, 3] - pose[:, :3, 3]).numpy()
    assert np.allclose(shift.std(0), 0.03, rtol=0.05) and np.allclose(shift.mean(0), 0.0, atol=0.002)
    relative = out[:, :3, :3] @ pose[:, :3, :3].transpose(1, 2)
    cos = ((relative.diagonal(dim1=1, dim2=2).sum(1) - 1) / 2).clamp(-1, 1)
    angle = np.degrees(torch.arccos(cos).numpy())  # |N(0, 15 deg)|: its RMS is the standard deviation
    assert np.sqrt((angle**2).mean()) == pytest.approx(15.0, rel=0.05)
    axes = torch.stack(
        [
            relative[:, 2, 1] - relative[:, 1, 2],
            relative[:, 0, 2] - relative[:, 2, 0],
            relative[:, 1, 0] - relative[:, 0, 1],
        ],
        1,
    )
    axes = axes / torch.linalg.vector_norm(axes, dim=1, keepdim=True)
    assert np.abs(axes.mean(0).numpy()).max() < 0.03  # no preferred axis direction


@pytest.mark.parametrize("name", ["random", "calibration_noise"])
def test_the_engine_draws_the_cores_noise_for_the_same_frame(name):
    pose, cameras = poses(40, seed=3), poses(40, seed=4)
    style = PRESETS[name]
    moved = jittered(pose, style.jitter, sample_keys(pose[:, :3, :]), cameras)
    K = np.array([[100.0, 0.0, 32.0], [0.0, 100.0, 32.0], [0.0, 0.0, 1.0]])
    for f in range(40):
        ee = EndEffector.from_matrix(pose[f].numpy(), True)
        core = core_jittered(ee, style, Camera(K, cameras[f].numpy(), 64, 64))
        np.testing.assert_allclose(moved[f].numpy(), core.world_from_ee, rtol=0, atol=1e-12)
