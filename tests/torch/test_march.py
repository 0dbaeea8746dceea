"""The batched ray march against the core's trace_batch: start and stop pixels, counts, visibility."""

from dataclasses import replace

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="needs the torch extra: pip install 'aimbot[torch]'")

import aimbot  # noqa: E402
from aimbot import Camera, EndEffector, InputError, synthetic  # noqa: E402
from aimbot.torch import CameraBatch, trace  # noqa: E402

WIDTH, HEIGHT, FRAMES = 160, 120, 40


def random_poses(count, seed):
    rng = np.random.default_rng(seed)
    poses = [
        synthetic.gripper_pose(
            tuple(rng.uniform([-0.1, -0.25, 0.05], [0.2, 0.1, 0.4])), float(rng.uniform(-60, 60)), bool(rng.integers(2))
        )
        for _ in range(count)
    ]
    return EndEffector(
        np.stack([p.position for p in poses]),
        np.stack([p.quat for p in poses]),
        np.array([p.is_open for p in poses]),
        "xyzw",
    )


def views(kind, seed=0):
    scene = synthetic.Scene()
    ee = random_poses(FRAMES, seed)
    if kind == "fixed":
        camera = synthetic.fixed_camera(WIDTH, HEIGHT)
        return np.stack([scene.render(camera)[1]] * FRAMES), camera, ee
    cameras = [synthetic.wrist_camera(ee.frame(i), WIDTH, HEIGHT) for i in range(FRAMES)]
    depth = np.stack([scene.render(c)[1] for c in cameras])
    return depth, Camera(cameras[0].K, np.stack([c.cam_from_world for c in cameras]), WIDTH, HEIGHT), ee


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
@pytest.mark.parametrize("holes", ["pass", "block"])
def test_start_and_stop_match_the_core(kind, dtype, holes):
    depth, camera, ee = views(kind)
    depth[:, ::7, ::5] = np.nan  # holes on the way
    config = aimbot.TraceConfig(holes=holes)
    expected = aimbot.trace_batch(depth, camera, ee, kind=kind, config=config)
    ray = trace(torch.from_numpy(depth), camera, ee, kind=kind, config=config, dtype=dtype)
    assert np.array_equal(ray.start_visible.numpy(), expected.start_visible)
    assert np.array_equal(ray.num_points.numpy(), expected.num_points)
    marched = ray.visible.shape[1]  # the longest march of the batch
    assert (
        np.array_equal(ray.visible.numpy(), expected.visible[:, :marched]) and not expected.visible[:, marched:].any()
    )
    assert np.array_equal(np.isnan(ray.stop_uv.numpy()), np.isnan(expected.stop_uv))
    assert np.isfinite(expected.stop_uv).all(1).sum() > FRAMES // 3
    tolerance = 1e-9 if dtype == torch.float64 else 1e-3  # pixels (the brief's bound is 0.5 px)
    np.testing.assert_allclose(ray.start_uv.numpy(), expected.start_uv, atol=tolerance)
    np.testing.assert_allclose(ray.stop_uv.numpy(), expected.stop_uv, atol=tolerance)
    np.testing.assert_allclose(ray.distance_m.numpy(), expected.distance_m, atol=1e-6)


@pytest.mark.parametrize("tolerance", [0, 1, 3])
def test_the_tolerance_counts_invisible_points_in_total(tolerance):
    depth, camera, ee = views("fixed", seed=1)
    config = aimbot.TraceConfig(tolerance=tolerance, step_m=0.01)
    expected = aimbot.trace_batch(depth, camera, ee, config=config)
    ray = trace(torch.from_numpy(depth), camera, ee, config=config, dtype=torch.float64)
    assert np.array_equal(ray.num_points.numpy(), expected.num_points)
    assert np.array_equal(
        ray.last_visible.numpy(), np.where(np.isnan(expected.distance_m), -1, np.round(expected.distance_m / 0.01) - 1)
    )


def test_a_ray_on_a_pixel_boundary_reads_the_pixel_after_it_in_float32():
    """A wrist camera looking along the gripper's axis: the ray runs along cx = (W - 1) / 2, a boundary."""
    k = aimbot.intrinsics_from_fov(60.0, WIDTH, HEIGHT)
    ee = EndEffector.from_euler([0.0, 0.0, 0.3], [180.0, 0.0, 0.0], True, degrees=True)
    camera = Camera.from_world_from_cam(k, ee.world_from_ee, WIDTH, HEIGHT)
    depth = np.full((HEIGHT, WIDTH), 0.2013, np.float32)
    depth[:, WIDTH // 2 :] = 0.2513  # the pixel after the boundary is 5 cm deeper
    expected = aimbot.trace(depth, camera, ee, kind="wrist")
    ray = trace(
        torch.from_numpy(depth[None]),
        CameraBatch(k, camera.cam_from_world),
        ee,
        kind="wrist",
    )
    assert expected.last_visible == 48  # the deeper pixel: 0.2513 m - epsilon
    assert ray.last_visible.item() == expected.last_visible


def test_integer_depth_needs_a_scale():
    depth, camera, ee = views("fixed")
    millimetres = torch.from_numpy(np.nan_to_num(depth * 1000, posinf=0).astype(np.uint16).astype(np.int32))
    with pytest.raises(InputError, match="depth_scale"):
        trace(millimetres, camera, ee)
    ray = trace(millimetres, camera, ee, depth_scale=0.001, dtype=torch.float64)
    metres = np.nan_to_num(depth * 1000, posinf=0).astype(np.uint16) * 0.001
    expected = aimbot.trace_batch(metres, camera, ee)
    assert np.array_equal(ray.num_points.numpy(), expected.num_points)


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
def test_views_march_with_their_own_step_and_tolerance_like_the_core(kind):
    depth, camera, ee = views(kind, seed=2)
    config = aimbot.TraceConfig(step_m=0.01, tolerance=18, wrist_step_m=0.003, wrist_tolerance=12)
    expected = aimbot.trace_batch(depth, camera, ee, kind=kind, config=config)
    ray = trace(torch.from_numpy(depth), camera, ee, kind=kind, config=config, dtype=torch.float64)
    assert ray.step_m == config.step_for(kind)
    assert np.array_equal(ray.num_points.numpy(), expected.num_points)
    reached = ray.last_visible.numpy() >= 0  # a point visible beyond the origin
    assert reached.sum() > FRAMES // 3
    np.testing.assert_allclose(ray.distance_m.numpy(), expected.distance_m, atol=1e-9)


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_a_stop_point_at_the_origin_is_at_distance_zero_like_the_core(kind, dtype):
    """Origin visible, no marched point visible (contact, docs/conventions.md): distance 0, the stop pixel
    is the origin's, and ``surface_at_origin`` says whether a surface hid the first point."""
    depth, camera, ee = views(kind, seed=2)
    expected = aimbot.trace_batch(depth, camera, ee, kind=kind)
    ray = trace(torch.from_numpy(depth), camera, ee, kind=kind, dtype=dtype)
    at_origin = expected.start_visible & (expected.distance_m == 0)
    assert at_origin.any()  # the case under test occurs in these views
    assert np.array_equal(ray.at_origin.numpy(), at_origin)
    np.testing.assert_allclose(ray.distance_m.numpy(), expected.distance_m, atol=1e-6)
    np.testing.assert_allclose(ray.stop_uv.numpy(), expected.stop_uv, atol=1e-9 if dtype == torch.float64 else 1e-3)
    assert np.array_equal(ray.surface_at_origin.numpy(), expected.surface_at_origin)


@pytest.mark.parametrize("kind", ["fixed", "wrist"])
@pytest.mark.parametrize("patch", [2, 3])
@pytest.mark.parametrize("holes", ["pass", "block"])
def test_an_occlusion_patch_marches_like_the_core(kind, patch, holes):
    depth, camera, ee = views(kind)
    depth[:, ::7, ::5] = np.nan  # holes inside some patches
    config = aimbot.TraceConfig(occlusion_patch_px=patch, holes=holes, depth_epsilon_m=0.0)
    expected = aimbot.trace_batch(depth, camera, ee, kind=kind, config=config)
    one_pixel = aimbot.trace_batch(depth, camera, ee, kind=kind, config=replace(config, occlusion_patch_px=1))
    assert not np.array_equal(expected.num_points, one_pixel.num_points)  # the patch changes the marches
    ray = trace(torch.from_numpy(depth), camera, ee, kind=kind, config=config, dtype=torch.float64)
    assert np.array_equal(ray.start_visible.numpy(), expected.start_visible)
    assert np.array_equal(ray.num_points.numpy(), expected.num_points)
    assert np.array_equal(ray.visible.numpy(), expected.visible[:, : ray.visible.shape[1]])
    np.testing.assert_allclose(ray.stop_uv.numpy(), expected.stop_uv, atol=1e-9)
    np.testing.assert_allclose(ray.distance_m.numpy(), expected.distance_m, atol=1e-9)
