"""The jitter presets' noise is keyed on values every machine computes alike (aimbot.noise): a pose a few
ulps away (another CPU's rounding) draws the same noise, another frame other noise, and every path that
misaligns a frame (one view, augment, render_batch) draws the same."""

import numpy as np
import pytest

import aimbot
from aimbot import PRESETS, EndEffector, synthetic
from aimbot.noise import KEY_RESOLUTION, frame_keys, pose_values
from aimbot.render import jittered

NOISY_PRESETS = ["random", "calibration_noise"]


def ulp_away(values, steps=1):
    """``values`` moved ``steps`` float64 ulps up, entry by entry: what another machine's rounding does."""
    out = np.array(values, dtype=np.float64)
    for _ in range(steps):
        out = np.nextafter(out, np.inf)
    return out


def random_frames(count, seed=0):
    rng = np.random.default_rng(seed)
    positions = rng.uniform([-0.3, -0.3, 0.05], [0.3, 0.3, 0.5], (count, 3))
    quats = rng.normal(size=(count, 4))
    return EndEffector(positions, quats, np.ones(count, bool), "xyzw")


@pytest.mark.parametrize("name", NOISY_PRESETS)
def test_a_pose_and_camera_a_few_ulps_away_draw_the_same_noise(name):
    style = PRESETS[name]
    frames = random_frames(200)
    camera = synthetic.fixed_camera(64, 64)
    moved = jittered(frames, style, camera)
    for steps in (1, 3):
        near = EndEffector(ulp_away(frames.position, steps), ulp_away(frames.quat, steps), frames.is_open, "xyzw")
        pose = ulp_away(camera.cam_from_world, steps)
        near_camera = aimbot.Camera(camera.K, pose, camera.width, camera.height)
        again = jittered(near, style, near_camera)
        # the same noise: the misaligned poses differ by what the inputs differ by, not by a new draw
        np.testing.assert_allclose(again.position, moved.position, rtol=0, atol=1e-12)
        np.testing.assert_allclose(again.rotation, moved.rotation, rtol=0, atol=1e-12)


def test_other_frames_draw_other_noise_and_the_same_frame_the_same_noise_on_each_path():
    style = PRESETS["random"]
    frames = random_frames(50, seed=1)
    shifts = jittered(frames, style).position - frames.position
    assert len({tuple(np.round(s, 12)) for s in shifts}) == 50
    a_mm_away = EndEffector(frames.position + 0.001, frames.quat, frames.is_open, frames.quat_order)
    assert np.abs(jittered(a_mm_away, style).position - a_mm_away.position - shifts).min() > 1e-6
    # one frame alone, and the same frame within a batch, get the same noise
    for f in (0, 17, 49):
        alone = jittered(frames.frame(f), style)
        np.testing.assert_allclose(alone.position - frames.position[f], shifts[f], rtol=0, atol=1e-15)


def test_quaternion_order_and_sign_do_not_change_the_noise():
    style = PRESETS["random"]
    ee = synthetic.gripper_pose()
    x, y, z, w = ee.quat
    variants = [
        EndEffector(ee.position, [w, x, y, z], True, "wxyz"),
        EndEffector(ee.position, -ee.quat, True, "xyzw"),
        EndEffector.from_matrix(ee.world_from_ee, True),
    ]
    expected = jittered(ee, style)
    for variant in variants:
        np.testing.assert_allclose(jittered(variant, style).position, expected.position, rtol=0, atol=1e-12)


def test_render_batch_misaligns_each_frame_as_a_single_view_does():
    style = PRESETS["calibration_noise"]
    scene = synthetic.Scene()
    camera = synthetic.fixed_camera(64, 48)
    rgb, depth = scene.render(camera)
    frames = EndEffector(
        np.array([[0.05, -0.1, 0.2], [0.06, -0.11, 0.21], [0.04, -0.12, 0.22]]),
        np.tile(synthetic.gripper_pose().quat, (3, 1)),
        np.ones(3, bool),
        "xyzw",
    )
    batch = aimbot.render_batch(np.stack([rgb] * 3), np.stack([depth] * 3), camera, frames, kind="fixed", style=style)
    for f in range(3):
        np.testing.assert_array_equal(batch[f], aimbot.shooting_line(rgb, depth, camera, frames.frame(f), style=style))


def test_keys_round_values_to_the_stated_resolution():
    values = np.array([[0.0, 0.25, -1.5, 3.0]])
    key = frame_keys(values)
    assert frame_keys(values + 0.4 * KEY_RESOLUTION)[0] == key[0]
    assert frame_keys(-0.0 * values)[0] == frame_keys(0.0 * values)[0]
    assert frame_keys(values + KEY_RESOLUTION)[0] != key[0]
    assert frame_keys(values, extra=[1])[0] != key[0]
    assert frame_keys(np.array([[1e300, -1e300, 0.0, 0.0]])).shape == (1,)  # absurd but finite: still a key
    assert pose_values(np.eye(3)[None], np.array([[1.0, 2.0, 3.0]])).tolist() == [
        [1.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 2.0, 0.0, 0.0, 1.0, 3.0]
    ]
