"""AimBot cues on PyTorch tensors: a batched engine and a data-loader transform (extra ``aimbot[torch]``).

The engine traces and draws a whole batch of views on one device (CPU or GPU) with the rules of the
numba core; the transform applies it to the samples or collated batches of a data loader.

    from aimbot.torch import CameraBatch, EndEffectorBatch, render
    images = render(images, depth, CameraBatch(K, cam_from_world), EndEffectorBatch(world_from_ee, is_open),
                    kind="fixed", style="default")
"""

from aimbot.torch.cues import CameraBatch, EndEffectorBatch, composite, cue_layer, render, trace
from aimbot.torch.geometry import axis_angle_to_matrix, invert_rigid, quat_to_matrix, rigid_transform
from aimbot.torch.jitter import jittered, sample_keys
from aimbot.torch.march import RayMarch
from aimbot.torch.transform import CameraFeatures, DrawCues, EndEffectorFeatures

__all__ = [
    "CameraBatch",
    "CameraFeatures",
    "DrawCues",
    "EndEffectorBatch",
    "EndEffectorFeatures",
    "RayMarch",
    "axis_angle_to_matrix",
    "composite",
    "cue_layer",
    "invert_rigid",
    "jittered",
    "quat_to_matrix",
    "render",
    "rigid_transform",
    "sample_keys",
    "trace",
]
