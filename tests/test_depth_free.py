"""Depth-free fallbacks: a plane's depth image and a user-supplied depth estimator."""

import numpy as np
import pytest

import aimbot
from aimbot.depth_free import Plane, depth_from, estimator_depth, plane_depth
from aimbot.synthetic import Scene, fixed_camera, gripper_pose, wrist_camera


def test_plane_depth_matches_the_rendered_table_where_no_box_is_seen():
    camera = fixed_camera(96, 80)
    _, true_depth = Scene().render(camera)
    _, table_only = Scene(box_min=(5, 5, 0), box_max=(5.1, 5.1, 0.1)).render(camera)  # box out of view
    depth = plane_depth(camera, Plane.horizontal(0.0))
    assert depth.shape == (80, 96) and depth.dtype == np.float32
    seen = np.isfinite(table_only)
    np.testing.assert_allclose(depth[seen], table_only[seen], rtol=1e-5)
    assert np.isnan(depth[~seen]).all()  # above the horizon: holes
    # The box stands on the table: the plane sees through it (farther than the true surface there).
    box = true_depth < table_only - 1e-3
    assert box.any() and (depth[box] > true_depth[box]).all()


def test_plane_depth_of_a_moving_camera_has_one_image_per_pose():
    ees = [gripper_pose((0.06, -0.12, h)) for h in (0.2, 0.3)]
    camera = aimbot.Camera(
        wrist_camera(ees[0], 32, 24).K, np.stack([wrist_camera(e, 32, 24).cam_from_world for e in ees]), 32, 24
    )
    depth = plane_depth(camera, Plane.horizontal(0.0))
    assert depth.shape == (2, 24, 32)
    np.testing.assert_allclose(depth[0], plane_depth(camera.frame(0), Plane.horizontal(0.0)))
    assert np.nanmedian(depth[1]) > np.nanmedian(depth[0])  # higher camera, farther table


def test_trace_against_the_plane_stops_where_true_depth_stops_on_open_table():
    camera = fixed_camera(128, 128)
    ee = gripper_pose((0.05, -0.15, 0.15), tilt_deg=0.0)  # straight down, beside the box
    _, true_depth = Scene().render(camera)
    on_truth = aimbot.trace(true_depth, camera, ee)
    on_plane = aimbot.trace(depth_from("plane:z=0", np.zeros((128, 128, 3), np.uint8), camera), camera, ee)
    assert on_truth.distance_m == pytest.approx(on_plane.distance_m, abs=0.006)
    assert on_truth.distance_m == pytest.approx(0.15, abs=0.015)


def test_plane_specs_and_fit():
    assert Plane.from_spec("z=0.8") == Plane((0, 0, 1), 0.8)
    assert Plane.from_spec("0,0,2,1.6") == Plane((0, 0, 1), 0.8)
    for bad in ("w=1", "z=", "1,2,3", "0,0,0,1"):
        with pytest.raises(aimbot.InputError):
            Plane.from_spec(bad)
    rng = np.random.default_rng(0)
    xy = rng.uniform(-1, 1, size=(50, 2))
    points = np.column_stack([xy, 0.8 + 0.1 * xy[:, 0] + rng.normal(scale=1e-4, size=50)])
    plane = Plane.fit(points)
    expected = np.array([-0.1, 0, 1]) / np.linalg.norm([-0.1, 0, 1])
    np.testing.assert_allclose(np.abs(plane.normal), np.abs(expected), atol=1e-3)
    assert abs(plane.offset_m) == pytest.approx(0.8 / np.linalg.norm([-0.1, 0, 1]), abs=1e-3)
    with pytest.raises(aimbot.InputError, match="collinear"):
        Plane.fit([[0, 0, 0], [1, 1, 1], [2, 2, 2]])


def test_estimator_output_is_validated_like_depth():
    rgb = np.zeros((8, 10, 3), np.uint8)
    depth = estimator_depth(lambda image: np.full(image.shape[:2], 1.5), rgb)
    assert depth.dtype == np.float32 and depth.shape == (8, 10) and np.all(depth == 1.5)
    holes = estimator_depth(lambda image: np.array([[-1.0, np.inf, 0.0, np.nan, 2.0]] * 8 * 2).reshape(8, 10), rgb)
    assert np.isnan(holes).sum() == 64 and np.nanmax(holes) == 2.0
    with pytest.raises(aimbot.InputError, match="estimator output.*shape"):
        estimator_depth(lambda image: np.ones((4, 5)), rgb)
    with pytest.raises(aimbot.InputError, match="estimator output.*rectangular"):
        estimator_depth(lambda image: [[1.0, 2.0], [3.0]], rgb)
    with pytest.raises(aimbot.InputError, match="no valid pixel"):
        estimator_depth(lambda image: np.zeros((8, 10)), rgb)
    with pytest.raises(aimbot.InputError, match="depth_scale"):
        estimator_depth(lambda image: np.ones((8, 10), np.uint16), rgb)
    millimetres = estimator_depth(lambda image: np.full((8, 10), 1500, np.uint16), rgb, depth_scale=0.001)
    assert millimetres[0, 0] == pytest.approx(1.5)
    with pytest.raises(aimbot.InputError, match="callable"):
        depth_from(3.0, rgb, aimbot.Camera(np.eye(3), np.eye(4), 10, 8))  # type: ignore[arg-type]
    with pytest.raises(aimbot.InputError, match="depth source"):
        depth_from("sphere:r=1", rgb, aimbot.Camera(np.eye(3), np.eye(4), 10, 8))
