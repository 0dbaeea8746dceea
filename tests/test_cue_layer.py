"""The cues as a layer of their own (premultiplied RGBA): blended over the image it gives the drawn pixels
within 1 level, and it is zero wherever nothing is drawn, for every preset, fixed and wrist, one view and a
batch."""

from functools import partial

import numpy as np
import pytest

import aimbot
from aimbot import PRESETS, synthetic

WIDTH, HEIGHT = 96, 72


def views(is_open: bool):
    """``(kind, rgb, depth, camera, ee)`` of a fixed and a wrist view of the synthetic scene."""
    scene = synthetic.Scene()
    ee = synthetic.gripper_pose(is_open=is_open, gripper_width_m=0.08 if is_open else 0.04)
    out = []
    for kind, camera in (
        ("fixed", synthetic.fixed_camera(WIDTH, HEIGHT)),
        ("wrist", synthetic.wrist_camera(ee, WIDTH, HEIGHT)),
    ):
        rgb, depth = scene.render(camera)
        out.append((kind, rgb, depth, camera, ee))
    return out


def drawn(rgb, *, kind, depth, camera, ee, style):
    draw = aimbot.shooting_line if kind == "fixed" else aimbot.reticle
    return draw(rgb, depth, camera, ee, style=style)


def check_layer(layer, rgb, draw):
    """The invariant, for a layer of the cues ``draw(image)`` draws into an image: ``composite`` gives the
    drawn pixels within 1 level, and the layer is zero exactly where nothing is drawn. A pixel some shape
    covers (by at least 1/256) changes on a black or on a white image: one of them is at least 128 levels
    from the colour."""
    assert layer.dtype == np.float32 and layer.shape == (*rgb.shape[:-1], 4)
    assert layer.min() >= 0.0 and layer.max() <= 1.0
    assert np.all(layer[..., :3] <= layer[..., 3:] + 1e-6)  # premultiplied: colour at most the coverage
    covered = layer[..., 3] > 0  # may be empty: a misaligned (random) cue can leave the view
    for image in (rgb, np.zeros_like(rgb), np.full_like(rgb, 255)):
        expected = draw(image)
        difference = np.abs(aimbot.composite(image, layer).astype(int) - expected)
        assert difference.max() <= 1
        assert (difference > 0).any(-1).sum() <= max(4, covered.sum() // 20)
    touched = (draw(np.zeros_like(rgb)) != 0).any(-1) | (draw(np.full_like(rgb, 255)) != 255).any(-1)
    assert np.array_equal(covered, touched)
    assert np.all(layer[~touched] == 0)


@pytest.mark.parametrize("is_open", [True, False], ids=["open", "closed"])
@pytest.mark.parametrize("name", list(PRESETS))
def test_a_view_layer_blends_to_the_drawn_pixels(name, is_open):
    for kind, rgb, depth, camera, ee in views(is_open):
        layer = aimbot.cue_layer(depth, camera, ee, kind=kind, style=name)
        check_layer(layer, rgb, partial(drawn, kind=kind, depth=depth, camera=camera, ee=ee, style=name))


def test_a_hidden_end_effector_gives_an_empty_layer():
    kind, rgb, depth, camera, ee = views(True)[0]
    behind = synthetic.gripper_pose((0.0, 0.0, -0.5))  # under the table
    assert not np.array_equal(aimbot.cue_layer(depth, camera, ee), np.zeros((HEIGHT, WIDTH, 4)))
    assert np.array_equal(aimbot.cue_layer(depth, camera, behind), np.zeros((HEIGHT, WIDTH, 4), np.float32))


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
@pytest.mark.parametrize("name", list(PRESETS))
def test_batch_layers_blend_to_the_batch_pixels(name, kind):
    scene = synthetic.Scene()
    poses = [synthetic.gripper_pose((x, -0.1, 0.22), is_open=x > 0, gripper_width_m=0.04) for x in (-0.04, 0.02, 0.08)]
    cameras = [
        synthetic.fixed_camera(WIDTH, HEIGHT) if kind == "fixed" else synthetic.wrist_camera(p, WIDTH, HEIGHT)
        for p in poses
    ]
    rendered = [scene.render(camera) for camera in cameras]
    frames, depths = np.stack([rgb for rgb, _ in rendered]), np.stack([depth for _, depth in rendered])
    camera = aimbot.Camera(cameras[0].K, np.stack([c.cam_from_world for c in cameras]), WIDTH, HEIGHT)
    positions, quats = np.stack([p.position for p in poses]), np.stack([p.quat for p in poses])
    ees = aimbot.EndEffector(positions, quats, np.array([p.is_open for p in poses]), "xyzw", [0.04] * 3)
    layers = aimbot.cue_layer_batch(depths, camera, ees, kind=kind, style=name)
    for f, pose in enumerate(poses):

        def draw(image, f=f):
            batch = np.repeat(image[None], len(poses), 0)
            return aimbot.render_batch(batch, depths, camera, ees, kind=kind, style=name)[f]

        check_layer(layers[f], frames[f], draw)
        assert np.array_equal(layers[f], aimbot.cue_layer(depths[f], cameras[f], pose, kind=kind, style=name))


def test_composite_checks_its_inputs():
    rgb = np.zeros((4, 5, 3), np.uint8)
    with pytest.raises(aimbot.InputError, match="^layer: "):
        aimbot.composite(rgb, np.zeros((4, 5, 3), np.float32))
    with pytest.raises(aimbot.InputError, match="^layer: is 4x5"):
        aimbot.composite(rgb, np.zeros((5, 4, 4), np.float32))
    with pytest.raises(aimbot.InputError, match="^rgb: "):
        aimbot.composite(rgb.astype(float), np.zeros((4, 5, 4), np.float32))
