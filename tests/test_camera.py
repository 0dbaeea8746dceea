"""Camera and end-effector construction, conversions and validation."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from aimbot import Camera, EndEffector, InputError, intrinsics_from_fov, rigid_transform

K = np.array([[300.0, 0.0, 159.5], [0.0, 300.0, 119.5], [0.0, 0.0, 1.0]])


def test_camera_from_world_from_cam_inverts_pose():
    world_from_cam = rigid_transform(Rotation.from_euler("xyz", [2.0, 0.1, 0.3]).as_matrix(), [0.5, -0.2, 0.9])
    camera = Camera.from_world_from_cam(K, world_from_cam, 320, 240)
    np.testing.assert_allclose(camera.cam_from_world @ world_from_cam, np.eye(4), atol=1e-12)
    np.testing.assert_allclose(camera.world_from_cam, world_from_cam, atol=1e-12)


def test_pose6_matches_droid_convention():
    pose6 = np.array([0.4, -0.3, 0.6, 2.5, -0.2, 1.1])
    camera = Camera.from_pose6(K, pose6, 320, 240)
    expected = rigid_transform(Rotation.from_euler("xyz", pose6[3:]).as_matrix(), pose6[:3])
    np.testing.assert_allclose(camera.world_from_cam, expected, atol=1e-12)
    degrees = Camera.from_pose6(K, np.r_[pose6[:3], np.rad2deg(pose6[3:])], 320, 240, degrees=True)
    np.testing.assert_allclose(degrees.cam_from_world, camera.cam_from_world, atol=1e-9)


@given(
    st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3),
    st.lists(st.floats(-0.4, 0.4), min_size=3, max_size=3),
)
def test_projection_matrix_projects_like_the_camera(euler, point):
    """Camera.projection (what the kernels read) is K [R | t]: its last row gives the camera-frame z."""
    world_from_cam = rigid_transform(Rotation.from_euler("xyz", euler).as_matrix(), [0.1, -0.2, 0.3])
    camera = Camera.from_world_from_cam(K, world_from_cam, 320, 240)
    uv, z = camera.project(np.array([point]))
    homogeneous = camera.projection @ np.r_[point, 1.0]
    np.testing.assert_allclose(homogeneous[2], z[0], atol=1e-12)
    if z[0] > 1e-3:
        np.testing.assert_allclose(homogeneous[:2] / homogeneous[2], uv[0], rtol=1e-9, atol=1e-7)
    assert camera.shape == (240, 320) and camera.num_frames is None
    moving = Camera(K, np.stack([camera.cam_from_world] * 3), 320, 240)
    assert moving.projection.shape == (3, 3, 4) and moving.num_frames == 3
    np.testing.assert_allclose(moving.projection[1], camera.projection)


@given(st.integers(16, 1024), st.integers(16, 1024))
def test_resized_keeps_the_ray_through_each_pixel_centre_relation(width, height):
    camera = Camera.look_at(K, (0.0, -1.0, 1.0), (0.0, 0.0, 0.0), 320, 240)
    point = np.array([[0.05, 0.1, 0.02]])
    uv, _ = camera.project(point)
    uv_small, _ = camera.resized(width, height).project(point)
    # Pixel centres at integers: u' + 0.5 = (u + 0.5) * width / 320.
    np.testing.assert_allclose(uv_small[0] + 0.5, (uv[0] + 0.5) * [width / 320, height / 240], rtol=1e-9)


def test_symmetric_fov_camera_images_the_axis_between_centre_pixels():
    k = intrinsics_from_fov(90.0, 4, 2)
    assert k[0, 2] == 1.5 and k[1, 2] == 0.5 and k[0, 0] == pytest.approx(1.0)


def test_look_at_points_the_optical_axis_at_the_target():
    camera = Camera.look_at(K, (0.3, -0.6, 0.45), (0.0, 0.1, 0.05), 320, 240)
    uv, z = camera.project([[0.0, 0.1, 0.05]])
    np.testing.assert_allclose(uv[0], K[:2, 2], atol=1e-9)
    assert z[0] > 0
    # Image "down" (+v) points towards world -z (gravity).
    uv_low, _ = camera.project([[0.0, 0.1, -0.05]])
    assert uv_low[0, 1] > uv[0, 1]


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"K": np.eye(4)}, "K: has shape"),
        ({"K": np.diag([-300.0, 300.0, 1.0])}, "focal lengths"),
        ({"K": np.zeros((3, 3))}, "focal lengths"),
        ({"cam_from_world": np.diag([2.0, 2, 2, 1])}, "cam_from_world: is not a rigid"),
        ({"width": 0}, "width"),
        ({"height": 2.5}, "height"),
    ],
)
def test_camera_rejects_bad_arguments(kwargs, message):
    args = {"K": K, "cam_from_world": np.eye(4), "width": 320, "height": 240, **kwargs}
    with pytest.raises(InputError, match=message):
        Camera(**args)


def test_end_effector_constructors_agree():
    r = Rotation.from_euler("xyz", [3.0, 0.2, -0.4])
    position = np.array([0.1, 0.2, 0.3])
    from_quat = EndEffector(position, r.as_quat(), True, "xyzw")
    from_wxyz = EndEffector(position, r.as_quat()[[3, 0, 1, 2]], True, quat_order="wxyz")
    from_matrix = EndEffector.from_matrix(rigid_transform(r.as_matrix(), position), True)
    from_euler = EndEffector.from_euler(position, [3.0, 0.2, -0.4], True)
    from_axis_angle = EndEffector.from_axis_angle(position, r.as_rotvec(), True)
    for ee in (from_wxyz, from_matrix, from_euler, from_axis_angle):
        np.testing.assert_allclose(ee.rotation, from_quat.rotation, atol=1e-9)
        np.testing.assert_allclose(ee.world_from_ee[:3, 3], position)


def test_end_effector_batch():
    quats = Rotation.random(5, random_state=0).as_quat()
    ee = EndEffector(np.zeros((5, 3)), quats, np.array([True, False, True, True, False]), "xyzw")
    assert ee.num_frames == 5 and ee.rotation.shape == (5, 3, 3)
    assert ee.frame(1).is_open is False
    np.testing.assert_allclose(ee.frame(3).rotation, Rotation.from_quat(quats[3]).as_matrix(), atol=1e-12)


@pytest.mark.parametrize(
    "args, message",
    [
        (([0, 0, np.nan], [0, 0, 0, 1], True), "position: contains NaN"),
        (([0, 0, 0], [0, 0, 0, 0], True), "quat: has zero norm"),
        (([0, 0], [0, 0, 0, 1], True), "position: has shape"),
        (([0, 0, 0], [0, 0, 0, 1], "open"), "is_open"),
        ((np.zeros((2, 3)), np.tile([0, 0, 0, 1.0], (3, 1)), [True, True]), "quat: has shape"),
    ],
)
def test_end_effector_rejects_bad_pose(args, message):
    with pytest.raises(InputError, match=message):
        EndEffector(*args, "xyzw")
