"""A map-style PyTorch dataset of the synthetic table-top scene, laid out like a LeRobot sample.

For examples, tests and benchmarks of :class:`aimbot.torch.DrawCues`: frame ``i`` is a gripper pose
around the box (seeded by ``i``), seen by the fixed camera and by the wrist camera, with RGB as LeRobot
returns it (``(3, H, W)`` float in ``[0, 1]``), depth ``(1, H, W)`` metres, and the camera geometry and
end-effector state as features.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from aimbot import synthetic
from aimbot.torch.transform import CameraFeatures, DrawCues, EndEffectorFeatures

FRONT, WRIST = "observation.images.front", "observation.images.wrist"


@dataclass(frozen=True)
class SyntheticFrames(torch.utils.data.Dataset):
    """``length`` frames of the scene at ``width x height``; picklable (DataLoader workers).

    Sample keys: ``observation.images.{front,wrist}`` ``(3, H, W)`` float32 in ``[0, 1]``,
    ``observation.images.{front,wrist}_depth`` ``(1, H, W)`` float32 metres (``inf``: no surface),
    ``observation.front.K`` / ``observation.wrist.K`` ``(3, 3)``, ``observation.front.cam_from_world`` and
    ``observation.wrist.ee_from_cam`` ``(4, 4)``, ``observation.state`` ``(8,)``: position (metres),
    quaternion ``xyzw`` of ``world_from_ee``, finger opening (metres), ``index``.
    """

    length: int = 64
    width: int = 128
    height: int = 128

    def __len__(self) -> int:
        return self.length

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        rng = np.random.default_rng(index)
        position = tuple(rng.uniform([-0.05, -0.2, 0.12], [0.15, 0.05, 0.35]))
        is_open = bool(rng.integers(2))
        width_m = 0.08 if is_open else 0.04
        ee = synthetic.gripper_pose(position, float(rng.uniform(-40, 40)), is_open, width_m)
        scene = synthetic.Scene()
        sample: dict[str, torch.Tensor] = {}
        for key, camera in (
            (FRONT, synthetic.fixed_camera(self.width, self.height)),
            (WRIST, synthetic.wrist_camera(ee, self.width, self.height)),
        ):
            rgb, depth = scene.render(camera)
            sample[key] = torch.from_numpy(rgb).permute(2, 0, 1).float() / 255
            sample[key + "_depth"] = torch.from_numpy(depth)[None]
            sample[key.replace("images.", "") + ".K"] = torch.from_numpy(camera.K.copy()).float()
        sample["observation.front.cam_from_world"] = torch.from_numpy(
            synthetic.fixed_camera(self.width, self.height).cam_from_world.copy()
        ).float()
        sample["observation.wrist.ee_from_cam"] = torch.from_numpy(synthetic.EE_FROM_WRIST_CAM.copy()).float()
        state = np.concatenate([ee.position, ee.quat, [width_m]])
        sample["observation.state"] = torch.from_numpy(state).float()
        sample["index"] = torch.tensor(index)
        return sample

    @staticmethod
    def draw_cues(style: str = "default", drop_depth: bool = True) -> DrawCues:
        """The :class:`DrawCues` transform reading this dataset's features (open: finger opening > 6 cm)."""
        return DrawCues(
            cameras=(
                CameraFeatures(
                    FRONT, FRONT + "_depth", "fixed", "observation.front.K", "observation.front.cam_from_world"
                ),
                CameraFeatures(
                    WRIST, WRIST + "_depth", "wrist", "observation.wrist.K", ee_from_cam="observation.wrist.ee_from_cam"
                ),
            ),
            ee=EndEffectorFeatures(
                position="observation.state[0:3]",
                rotation="observation.state[3:7]",
                rotation_format="quat_xyzw",
                is_open="observation.state[7]",
                open_threshold=0.06,
                gripper_width_m="observation.state[7]",
            ),
            style=style,
            drop_depth=drop_depth,
        )
