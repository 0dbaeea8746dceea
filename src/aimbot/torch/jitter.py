"""The "random" control on tensors: end-effector poses misaligned by a noise keyed per sample.

The keys and the noise are the core's (:mod:`aimbot.noise`): a sample's key comes from its pose (position
and rotation matrix) rounded to :data:`aimbot.noise.KEY_RESOLUTION`, optionally mixed with a per-sample
key such as the frame index, and the 7 normal draws of a key are the same integer hash and Box-Muller
transform. So a given sample is misaligned the same way on any device, in any batch, on any machine, and
as :func:`aimbot.render.jittered` misaligns the same frame. The keys and the draws are computed on the CPU
(a few microseconds per sample, one transfer per batch); the misaligned poses on the poses' device.
"""

from __future__ import annotations

import numpy as np
import torch

from aimbot.errors import fail
from aimbot.noise import camera_values, frame_keys, motions
from aimbot.style import Jitter
from aimbot.torch.geometry import invert_rigid, rigid_transform


def _cpu_float64(values: torch.Tensor) -> np.ndarray:
    return values.detach().to(device="cpu", dtype=torch.float64).numpy()


def sample_keys(values: torch.Tensor, extra: torch.Tensor | None = None) -> torch.Tensor:
    """``(B,)`` int64 keys in ``[0, 2**32)`` of each sample's key ``values`` ``(B, ...)``, on their device.

    Convention:
        ``values`` are a pose's top rows ``world_from_ee[:, :3, :]`` ``(B, 3, 4)`` (the core's key
        values, :func:`aimbot.noise.pose_values`) or any values in metres / unitless, rounded to
        :data:`aimbot.noise.KEY_RESOLUTION` (compute them in float64: float32 rounding errors reach a tenth
        of the resolution). ``extra`` ``(B,)`` non-negative integers (a frame index, an epoch) are mixed
        in when given.
    """
    extra_values = None if extra is None else extra.detach().cpu().numpy()
    keys = frame_keys(_cpu_float64(values), extra_values)
    return torch.from_numpy(keys.astype(np.int64)).to(values.device)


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
        poses = _cpu_float64(cam_from_world.expand(world_from_ee.shape[0], 4, 4))
        keys = torch.from_numpy(frame_keys(camera_values(poses), keys.cpu().numpy()).astype(np.int64))
    turns, shifts = motions(keys.cpu().numpy(), jitter.seed, jitter.position_std_m, jitter.rotation_std_deg)
    turn = torch.from_numpy(turns).to(world_from_ee)
    shift = torch.from_numpy(shifts).to(world_from_ee)
    if jitter.frame == "ee":
        return rigid_transform(turn @ world_from_ee[:, :3, :3], world_from_ee[:, :3, 3] + shift)
    assert cam_from_world is not None
    return invert_rigid(cam_from_world) @ rigid_transform(turn, shift) @ cam_from_world @ world_from_ee
