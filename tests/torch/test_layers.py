"""The tensor engine's cues as layers of their own: composited over the images they give the drawn pixels
(within 1 level for uint8, float rounding for float images), zero where nothing is drawn, for every preset,
fixed and wrist; and DrawCues(output="layer") beside the images of a batch or a sample."""

from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="needs the torch extra: pip install 'aimbot[torch]'")

import aimbot  # noqa: E402
from aimbot.torch import CameraBatch, EndEffectorBatch, composite, cue_layer, quat_to_matrix, render  # noqa: E402
from aimbot.torch.synthetic import FRONT, WRIST, SyntheticFrames  # noqa: E402
from aimbot.torch.transform import LAYER_SUFFIX  # noqa: E402

DATASET = SyntheticFrames(length=6, width=96, height=72)
BATCH = torch.utils.data.default_collate([DATASET[i] for i in range(len(DATASET))])


def batches(key, dtype=torch.float32):
    """``(kind, camera, ee)`` of one camera of :data:`BATCH`, as the engine takes them, computed in ``dtype``."""
    state = BATCH["observation.state"].to(dtype)
    pose = torch.eye(4, dtype=dtype).repeat(len(state), 1, 1)
    pose[:, :3, :3] = quat_to_matrix(state[:, 3:7])
    pose[:, :3, 3] = state[:, :3]
    if key == FRONT:
        cam_from_world = BATCH["observation.front.cam_from_world"].to(dtype)
    else:
        cam_from_world = torch.linalg.inv(pose @ BATCH["observation.wrist.ee_from_cam"].to(dtype))
    camera = CameraBatch(BATCH[key.replace("images.", "") + ".K"].to(dtype), cam_from_world)
    return ("fixed" if key == FRONT else "wrist"), camera, EndEffectorBatch(pose, state[:, 7] > 0.06, state[:, 7])


@pytest.mark.parametrize("key", [FRONT, WRIST], ids=["fixed", "wrist"])
@pytest.mark.parametrize("name", list(aimbot.PRESETS))
def test_engine_layers_blend_to_the_drawn_pixels_and_are_zero_elsewhere(name, key):
    kind, camera, ee = batches(key)
    depth = BATCH[key + "_depth"]
    layers = cue_layer(depth, camera, ee, kind=kind, style=name)
    assert layers.dtype == torch.float32 and layers.shape == (len(DATASET), 4, 72, 96)
    covered = layers[:, 3] > 0
    assert covered.flatten(1).any(1).sum() >= len(DATASET) // 3
    float_images = BATCH[key]
    for images in (float_images, (float_images * 255).round().to(torch.uint8)):
        drawn = render(images, depth, camera, ee, kind=kind, style=name)
        difference = (composite(images, layers).double() - drawn.double()).abs()
        if images.dtype == torch.uint8:
            assert difference.max() <= 1
            assert (difference > 0).any(1).sum() <= max(8, int(covered.sum()) // 5)  # few pixels off by 1
        else:
            assert difference.max() <= 1e-4
    black, white = torch.zeros_like(float_images), torch.ones_like(float_images)
    touched = (render(black, depth, camera, ee, kind=kind, style=name) != 0).any(1) | (
        render(white, depth, camera, ee, kind=kind, style=name) != 1
    ).any(1)
    assert torch.equal(covered, touched)
    assert torch.all(layers.permute(0, 2, 3, 1)[~touched] == 0)
    last = cue_layer(depth, camera, ee, kind=kind, style=name, channels_last=True)
    assert torch.equal(last, layers.permute(0, 2, 3, 1))


@pytest.mark.parametrize("name", ["default", "bullseye", "official_libero"])
def test_engine_layers_are_the_core_layers(name):
    for key in (FRONT, WRIST):
        kind, camera, ee = batches(key, torch.float64)  # the core's precision: the same geometry
        depth = BATCH[key + "_depth"]
        layers = cue_layer(depth, camera, ee, kind=kind, style=name, channels_last=True, dtype=torch.float64)
        for i in range(len(DATASET)):
            core_camera = aimbot.Camera(camera.K[i].numpy(), camera.cam_from_world[i].numpy(), 96, 72)
            core_ee = aimbot.EndEffector.from_matrix(ee.world_from_ee[i].numpy(), bool(ee.is_open[i]))
            core = aimbot.cue_layer(depth[i, 0].numpy(), core_camera, core_ee, kind=kind, style=name)
            assert np.abs(layers[i].numpy() - core).max() <= 1e-6


@pytest.mark.parametrize("batched", [True, False], ids=["batch", "sample"])
def test_draw_cues_adds_layers_beside_the_images(batched):
    sample = BATCH if batched else DATASET[0]
    drawn = DATASET.draw_cues()(sample)
    out = replace(DATASET.draw_cues(), output="layer")(sample)
    for key in (FRONT, WRIST):
        assert torch.equal(out[key], sample[key])  # the images are left as they are
        layer = out[key + LAYER_SUFFIX]
        assert layer.dtype == torch.float32 and layer.shape == (*sample[key].shape[:-3], 4, 72, 96)
        views = layer.reshape(-1, 4, 72, 96)
        blended = composite(sample[key].reshape(-1, 3, 72, 96), views).reshape(sample[key].shape)
        assert (blended - drawn[key]).abs().max() <= 1e-4
        assert views[:, 3].gt(0).any()
    assert FRONT + "_depth" not in out
    with pytest.raises(aimbot.InputError, match="^DrawCues.output: is 'mask'"):
        replace(DATASET.draw_cues(), output="mask")


def test_composite_checks_the_layers():
    images = BATCH[FRONT]
    with pytest.raises(aimbot.InputError, match="^layers: "):
        composite(images, torch.zeros(len(DATASET), 3, 72, 96))
    with pytest.raises(aimbot.InputError, match="^layers: has shape"):
        composite(images, torch.zeros(len(DATASET), 4, 96, 72))
