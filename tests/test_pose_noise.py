"""Training-time calibration noise: Jitter(frame="camera") draws what a miscalibrated camera draws."""

from dataclasses import replace

import numpy as np
import pytest

import aimbot
from aimbot.calibration_refine import miscalibrated
from aimbot.render import jittered
from aimbot.synthetic import Scene, fixed_camera, gripper_pose

NOISE = aimbot.Jitter(position_std_m=0.01, rotation_std_deg=1.0, seed=3, frame="camera")
STYLE = replace(aimbot.DEFAULT_STYLE, name="calibration_noise", jitter=NOISE)


def camera_error(camera: aimbot.Camera, ee: aimbot.EndEffector, moved: aimbot.EndEffector) -> np.ndarray:
    """The camera-frame error D with ``world_from_ee' = world_from_cam @ D @ cam_from_world @ world_from_ee``."""
    motion = moved.world_from_ee @ np.linalg.inv(ee.world_from_ee)
    return camera.cam_from_world @ motion @ camera.world_from_cam


def two_views() -> dict[str, aimbot.View]:
    """Two fixed cameras looking at the analytic scene from either side."""
    left = fixed_camera(96, 96)
    right = aimbot.Camera.look_at(left.K, (-0.2, -0.45, 0.38), (0.04, -0.04, 0.1), 96, 96)
    return {name: aimbot.View(*Scene().render(cam), cam) for name, cam in (("left", left), ("right", right))}


def test_camera_noise_is_the_cue_of_a_miscalibrated_camera():
    camera = fixed_camera(128, 128)
    ee = gripper_pose()
    _, depth = Scene().render(camera)
    moved = jittered(ee, STYLE, camera)
    error = camera_error(camera, ee, moved)
    np.testing.assert_allclose(error[:3, :3] @ error[:3, :3].T, np.eye(3), atol=1e-9)
    assert 0 < np.linalg.norm(error[:3, 3]) < 0.06
    noisy = aimbot.trace(depth, camera, moved)
    miscalibrated_trace = aimbot.trace(depth, miscalibrated(camera, error), ee)
    np.testing.assert_allclose(noisy.start_uv, miscalibrated_trace.start_uv, atol=1e-6)
    assert noisy.last_visible == miscalibrated_trace.last_visible
    np.testing.assert_allclose(noisy.stop_uv, miscalibrated_trace.stop_uv, atol=1e-6)
    assert np.linalg.norm(noisy.start_uv - aimbot.trace(depth, camera, ee).start_uv) > 0.5  # it did move


def test_camera_noise_has_the_stated_spread_and_is_reproducible():
    camera = fixed_camera(64, 64)
    rng = np.random.default_rng(0)
    positions = rng.uniform(-0.1, 0.1, size=(1500, 3)) + (0.05, -0.1, 0.2)
    ee = aimbot.EndEffector.from_euler(positions, np.tile([180.0, 0, 0], (1500, 1)), np.ones(1500, bool), degrees=True)
    moved = jittered(ee, STYLE, camera)
    errors = np.stack([camera_error(camera, ee.frame(f), moved.frame(f)) for f in range(0, 1500)])
    np.testing.assert_allclose(errors[:, :3, 3].std(axis=0), 0.01, rtol=0.1)
    angles = np.degrees(np.arccos(np.clip((np.trace(errors[:, :3, :3], axis1=1, axis2=2) - 1) / 2, -1, 1)))
    assert np.mean(angles) == pytest.approx(1.0 * np.sqrt(2 / np.pi), rel=0.1)  # |N(0, 1 deg)|
    np.testing.assert_array_equal(jittered(ee, STYLE, camera).position, moved.position)


def test_each_camera_gets_its_own_error_in_augment():
    ee = gripper_pose()
    views = two_views()
    out = aimbot.augment(views, ee, style=STYLE)
    for name, view in views.items():
        expected = aimbot.shooting_line(view.rgb, view.depth, view.camera, ee, style=STYLE)
        np.testing.assert_array_equal(out.images[name], expected)
    moved = {name: jittered(ee, STYLE, view.camera).position for name, view in views.items()}
    assert not np.allclose(moved["left"], moved["right"])
    shared = aimbot.augment(views, ee, style=replace(STYLE, jitter=replace(NOISE, frame="ee")))
    assert shared.traces["left"].origin.tolist() == shared.traces["right"].origin.tolist()


def test_camera_noise_needs_the_camera_and_a_known_frame():
    with pytest.raises(aimbot.InputError, match="camera"):
        jittered(gripper_pose(), STYLE)
    with pytest.raises(aimbot.InputError, match="Jitter.frame"):
        aimbot.Jitter(frame="world")  # type: ignore[arg-type]


def test_render_batch_of_a_moving_camera_matches_frame_by_frame_calls():
    from aimbot.synthetic import wrist_camera

    ees = [gripper_pose((0.06 - 0.02 * t, -0.12, 0.22)) for t in range(3)]
    cameras = [wrist_camera(ee, 64, 48) for ee in ees]
    frames = [Scene().render(cam) for cam in cameras]
    moving = aimbot.Camera(cameras[0].K, np.stack([c.cam_from_world for c in cameras]), 64, 48)
    batch_ee = aimbot.EndEffector(
        np.stack([e.position for e in ees]), np.stack([e.quat for e in ees]), [True] * 3, "xyzw"
    )
    rgb, depth = np.stack([f[0] for f in frames]), np.stack([f[1] for f in frames])
    batch = aimbot.render_batch(rgb, depth, moving, batch_ee, kind="wrist", style=STYLE)
    for t in range(3):
        single = aimbot.reticle(frames[t][0], frames[t][1], cameras[t], ees[t], style=STYLE)
        np.testing.assert_array_equal(batch[t], single)
    assert not np.array_equal(batch[0], aimbot.reticle(frames[0][0], frames[0][1], cameras[0], ees[0]))


# -- the calibration_noise preset --------------------------------------------------------------------------------


def test_the_calibration_noise_preset_is_the_default_cue_under_the_documented_camera_noise():
    preset = aimbot.PRESETS["calibration_noise"]
    assert preset.jitter == aimbot.Jitter(position_std_m=0.01, rotation_std_deg=1.0, seed=0, frame="camera")
    assert replace(preset, name="default", jitter=None) == aimbot.DEFAULT_STYLE
    assert aimbot.Style.resolve("calibration_noise") is preset


def test_the_calibration_noise_preset_is_seeded_and_reproducible():
    ee = gripper_pose()
    views = two_views()
    once = aimbot.augment(views, ee, style="calibration_noise")
    again = aimbot.augment(views, ee, style="calibration_noise")
    plain = aimbot.augment(views, ee, style="default")
    preset = aimbot.PRESETS["calibration_noise"]
    reseeded = replace(preset, jitter=replace(preset.jitter, seed=1))
    other = aimbot.augment(views, ee, style=reseeded)
    for name in views:
        np.testing.assert_array_equal(once.images[name], again.images[name])
        assert not np.array_equal(once.images[name], plain.images[name])
        assert not np.array_equal(once.images[name], other.images[name])


def test_the_calibration_noise_preset_moves_the_cue_by_the_first_order_amount_of_its_noise():
    # The end-effector dot (the cue's start point) of a camera-frame error D = (R, t) moves by J (w x p + t), J the
    # projection's Jacobian at the camera-frame point p, w the rotation vector (angle N(0, s_r) about a uniform
    # axis: covariance s_r^2 / 3 I), t ~ N(0, s_t^2 I): the RMS pixel shift is sqrt(trace(J C J^T)) with
    # C = s_t^2 I + s_r^2 / 3 (|p|^2 I - p p^T).
    camera = fixed_camera(256, 256)
    count = 600
    base = gripper_pose()
    positions = base.position + np.random.default_rng(0).normal(scale=1e-4, size=(count, 3))  # a key per frame
    ee = aimbot.EndEffector(positions, np.tile(base.quat, (count, 1)), np.ones(count, bool), "xyzw")
    moved = jittered(ee, aimbot.PRESETS["calibration_noise"], camera)
    shift = np.linalg.norm(camera.project(moved.position)[0] - camera.project(ee.position)[0], axis=1)
    p = camera.cam_from_world[:3, :3] @ base.position + camera.cam_from_world[:3, 3]
    f = camera.K[0, 0]
    jacobian = f / p[2] * np.array([[1.0, 0.0, -p[0] / p[2]], [0.0, 1.0, -p[1] / p[2]]])
    s_t, s_r = 0.01, np.radians(1.0)
    covariance = s_t**2 * np.eye(3) + s_r**2 / 3 * (p @ p * np.eye(3) - np.outer(p, p))
    expected_rms = np.sqrt(np.trace(jacobian @ covariance @ jacobian.T))
    assert 10.0 < expected_rms < 13.0  # pixels at 256x256 for this camera 0.5 m from the gripper
    assert np.sqrt(np.mean(shift**2)) == pytest.approx(expected_rms, rel=0.1)
