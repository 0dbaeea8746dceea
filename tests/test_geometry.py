"""Rotations, rigid transforms and projection, against SciPy and by property-based tests."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy.spatial.transform import Rotation

from aimbot import InputError
from aimbot.geometry import (
    axis_angle_to_matrix,
    check_rigid,
    euler_to_matrix,
    invert_rigid,
    matrix_to_quat,
    normalize_quat,
    project_points,
    quat_to_matrix,
    rigid_transform,
    transform_points,
)

finite = st.floats(-10, 10, allow_nan=False, allow_infinity=False)
quats = arrays(np.float64, 4, elements=st.floats(-1, 1)).filter(lambda q: np.linalg.norm(q) > 1e-3)
vectors = arrays(np.float64, 3, elements=finite)
angles = arrays(np.float64, 3, elements=st.floats(-np.pi, np.pi))


@given(quats)
def test_quaternion_orders_agree_with_scipy(q):
    expected = Rotation.from_quat(q).as_matrix()  # SciPy is xyzw
    np.testing.assert_allclose(quat_to_matrix(q, "xyzw"), expected, atol=1e-12)
    np.testing.assert_allclose(quat_to_matrix(q[[3, 0, 1, 2]], "wxyz"), expected, atol=1e-12)


def test_swapping_quaternion_order_changes_the_rotation():
    q = np.array([0.3, 0.1, -0.5, 0.8])
    assert not np.allclose(quat_to_matrix(q, "xyzw"), quat_to_matrix(q, "wxyz"))


@given(quats)
def test_matrix_to_quat_round_trips(q):
    r = quat_to_matrix(q)
    for order in ("xyzw", "wxyz"):
        np.testing.assert_allclose(quat_to_matrix(matrix_to_quat(r, order), order), r, atol=1e-9)
    assert matrix_to_quat(r)[3] >= 0


@pytest.mark.parametrize("axes", ["xyz", "zyx", "xzy", "XYZ", "ZYX", "ZXZ", "xyx"])
@given(a=angles)
@settings(max_examples=30)
def test_euler_matches_scipy(axes, a):
    np.testing.assert_allclose(euler_to_matrix(a, axes), Rotation.from_euler(axes, a).as_matrix(), atol=1e-12)
    np.testing.assert_allclose(
        euler_to_matrix(np.rad2deg(a), axes, degrees=True), Rotation.from_euler(axes, a).as_matrix(), atol=1e-9
    )


@given(vectors)
def test_axis_angle_matches_scipy(r):
    np.testing.assert_allclose(axis_angle_to_matrix(r), Rotation.from_rotvec(r).as_matrix(), atol=1e-9)


@given(quats, vectors, quats, vectors, arrays(np.float64, (5, 3), elements=finite))
def test_composition_reads_right_to_left(q1, t1, q2, t2, points):
    cam_from_world = rigid_transform(quat_to_matrix(q1), t1)
    world_from_ee = rigid_transform(quat_to_matrix(q2), t2)
    cam_from_ee = cam_from_world @ world_from_ee
    np.testing.assert_allclose(
        transform_points(cam_from_ee, points),
        transform_points(cam_from_world, transform_points(world_from_ee, points)),
        atol=1e-9,
    )
    np.testing.assert_allclose(invert_rigid(cam_from_world) @ cam_from_world, np.eye(4), atol=1e-9)


@given(arrays(np.float64, (7, 3), elements=st.floats(-2, 2)), st.floats(0.1, 3))
def test_projection_inverts_back_projection(xy, z):
    k = np.array([[300.0, 0.5, 130.2], [0.0, 310.0, 90.7], [0.0, 0.0, 1.0]])
    points = np.column_stack([xy[:, 0] * z, xy[:, 1] * z, np.full(7, z)])
    uv, depth = project_points(k, points)
    back = np.linalg.solve(k, np.column_stack([uv, np.ones(7)]).T).T * z
    np.testing.assert_allclose(back, points, atol=1e-7)
    np.testing.assert_allclose(depth, z)


def test_point_on_optical_axis_lands_on_principal_point():
    k = np.array([[200.0, 0, 63.5], [0, 210.0, 47.5], [0, 0, 1]])
    uv, z = project_points(k, [[0.0, 0.0, 1.7]])
    np.testing.assert_allclose(uv[0], [63.5, 47.5])
    assert z[0] == 1.7


def test_points_behind_the_camera_project_to_nan():
    uv, z = project_points(np.eye(3), [[0.1, 0.1, -1.0], [0.0, 0.0, 0.0]])
    assert np.isnan(uv).all() and (z <= 0).all()


def test_batched_shapes():
    q = Rotation.random(6, random_state=1).as_quat().reshape(2, 3, 4)
    assert quat_to_matrix(q).shape == (2, 3, 3, 3)
    assert rigid_transform(quat_to_matrix(q), np.zeros((2, 3, 3))).shape == (2, 3, 4, 4)


@pytest.mark.parametrize(
    "bad, message",
    [
        (np.diag([1.0, 1.0, 2.0, 1.0]), "not a rigid transform"),
        (np.diag([1.0, -1.0, 1.0, 1.0]), "not a rigid transform"),
        (np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]), "last row"),
        (np.eye(3), "shape"),
        (np.full((4, 4), np.nan), "NaN"),
    ],
)
def test_check_rigid_rejects_non_rigid(bad, message):
    with pytest.raises(InputError, match=message):
        check_rigid(bad, "cam_from_world")


def test_quaternion_errors_name_the_argument():
    with pytest.raises(InputError, match="quat: has zero norm"):
        normalize_quat([0, 0, 0, 0])
    with pytest.raises(InputError, match="quat_order"):
        normalize_quat([0, 0, 0, 1], "xyz")
    with pytest.raises(InputError, match="axes"):
        euler_to_matrix([0, 0, 0], "xYz")
