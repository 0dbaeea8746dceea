"""Sensor depth: uint16 to metres, alignment to colour, hole filling, intrinsics from the sensor."""

import numpy as np
import pytest

from aimbot.errors import InputError
from aimbot.geometry import euler_to_matrix, rigid_transform
from aimbot.robot.sensor import (
    Intrinsics,
    SensorDepthConfig,
    align_depth_to_color,
    fill_holes,
    resize_depth_nearest,
    sensor_depth,
)

COLOR = Intrinsics(fx=300.0, fy=310.0, ppx=159.3, ppy=120.8, width=320, height=240)
DEPTH = Intrinsics(fx=190.0, fy=190.0, ppx=100.0, ppy=80.0, width=200, height=160)
# A plane n . p = c in colour-camera coordinates (tilted, 0.8 to 1.2 m away).
PLANE_N = np.array([-0.3, 0.1, 1.0])
PLANE_C = 1.0


def _plane_depth(intr: Intrinsics, cam_from_color: np.ndarray) -> np.ndarray:
    """Analytic z-depth of the plane seen by a camera with pose ``color_from_cam = inv(cam_from_color)``."""
    color_from_cam = np.linalg.inv(cam_from_color)
    v, u = np.mgrid[0 : intr.height, 0 : intr.width].astype(np.float64)
    rays = np.stack([(u - intr.ppx) / intr.fx, (v - intr.ppy) / intr.fy, np.ones_like(u)], axis=-1)
    r, t = color_from_cam[:3, :3], color_from_cam[:3, 3]
    s = (PLANE_C - PLANE_N @ t) / (rays @ r.T @ PLANE_N)
    return s  # rays have z = 1 in the camera frame, so s is the z-depth


def test_align_reprojects_plane_exactly():
    color_from_depth = rigid_transform(euler_to_matrix([0.02, -0.03, 0.01]), [0.05, 0.004, -0.002])
    depth_true = _plane_depth(DEPTH, np.linalg.inv(color_from_depth))
    raw = np.round(depth_true / 0.001).astype(np.uint16)
    raw[40:42, 50:52] = 0  # a hole
    aligned = sensor_depth(raw, COLOR, depth_intrinsics=DEPTH, color_from_depth=color_from_depth)
    assert aligned.shape == (COLOR.height, COLOR.width) and aligned.dtype == np.float32
    expected = _plane_depth(COLOR, np.eye(4))
    valid = np.isfinite(aligned)
    # The depth camera's view covers the colour image except a border; inside it nearly every pixel lands.
    assert valid[30:-30, 40:-40].mean() > 0.97
    err = np.abs(aligned[valid] - expected[valid])
    assert np.median(err) < 1e-3 and err.max() < 6e-3  # quantisation 1 mm + footprint of a depth pixel


def test_align_keeps_the_nearest_surface():
    depth = np.full((DEPTH.height, DEPTH.width), 2.0)
    depth[70:90, 90:110] = 0.5  # a near box in front of a far wall
    aligned = align_depth_to_color(depth, DEPTH, COLOR, np.eye(4))
    # Colour pixel at the box centre: the box's corner rays hit the same colour pixels as wall pixels
    # only at its border; its centre must see the box.
    u, v = (
        (100 - DEPTH.ppx) * COLOR.fx / DEPTH.fx + COLOR.ppx,
        (80 - DEPTH.ppy) * COLOR.fy / DEPTH.fy + COLOR.ppy,
    )
    assert aligned[round(v), round(u)] == pytest.approx(0.5)
    assert aligned[5, 5] == pytest.approx(2.0)
    assert np.nanmin(aligned) == pytest.approx(0.5) and np.nanmax(aligned) == pytest.approx(2.0)


def test_already_aligned_depth_is_resized_nearest():
    raw = np.arange(12, dtype=np.uint16).reshape(3, 4) + 1
    raw[0, 0] = 0
    color = Intrinsics(fx=10.0, fy=10.0, ppx=3.5, ppy=2.5, width=8, height=6)
    out = sensor_depth(raw, color, SensorDepthConfig(depth_scale=0.001))
    assert out.shape == (6, 8)
    expected = np.where(raw > 0, raw.astype(np.float32) * np.float32(0.001), np.nan)
    np.testing.assert_allclose(out[1::2, 1::2], expected)
    assert np.isnan(out[0:2, 0:2]).all()  # the zero became a hole, copied to its 2x2 block
    same = resize_depth_nearest(raw, 4, 3)
    assert same is raw


def test_range_clipping_and_scale():
    raw = np.array([[100, 2000, 9000]], dtype=np.uint16)
    color = Intrinsics(fx=1.0, fy=1.0, ppx=1.0, ppy=0.0, width=3, height=1)
    out = sensor_depth(raw, color, SensorDepthConfig(depth_scale=0.0001, min_m=0.05, max_m=0.5))
    assert np.isnan(out[0, 0]) and out[0, 1] == pytest.approx(0.2) and np.isnan(out[0, 2])


def test_fill_holes_light():
    depth = np.full((9, 9), 1.0, dtype=np.float32)
    depth[4, 4] = 0.0  # a one-pixel hole next to a near and a far reading
    depth[3, 4] = 0.8
    depth[5, 5] = 1.3
    depth[0:9, 0:3] = np.nan  # a wide hole
    far = fill_holes(depth, iterations=1)
    near = fill_holes(depth, iterations=1, mode="nearest")
    assert far[4, 4] == pytest.approx(1.3) and near[4, 4] == pytest.approx(0.8)
    assert np.isfinite(far[:, 2]).all() and np.isnan(far[:, 1]).all()  # one pass fills one pixel ring
    assert np.isfinite(fill_holes(depth, iterations=3)).all()
    assert np.isnan(fill_holes(depth, iterations=0)[4, 4])
    with pytest.raises(InputError, match="mode"):
        fill_holes(depth, mode="mean")  # type: ignore[arg-type]


def test_errors_name_the_argument():
    with pytest.raises(InputError, match="depth_m"):
        align_depth_to_color(np.ones((5, 5)), DEPTH, COLOR, np.eye(4))
    with pytest.raises(InputError, match="depth_intrinsics"):
        sensor_depth(np.ones((4, 4), np.uint16), COLOR, color_from_depth=np.eye(4))
    with pytest.raises(InputError, match="intrinsics"):
        Intrinsics(fx=0.0, fy=1.0, ppx=0.0, ppy=0.0, width=1, height=1)


def test_intrinsics_from_realsense_description():
    rs = pytest.importorskip("pyrealsense2", reason="pyrealsense2 (extra 'realsense') provides rs.intrinsics")
    intr = rs.intrinsics()
    intr.width, intr.height = 640, 480
    intr.fx, intr.fy, intr.ppx, intr.ppy = 615.2, 615.9, 321.4, 239.1
    intr.model = rs.distortion.inverse_brown_conrady
    intr.coeffs = [0.0, 0.0, 0.0, 0.0, 0.0]
    ours = Intrinsics.from_realsense(intr)
    assert ours.model == "inverse_brown_conrady" and ours.coeffs == (0.0,) * 5
    np.testing.assert_allclose(ours.K, [[615.2, 0, 321.4], [0, 615.9, 239.1], [0, 0, 1]], atol=1e-4)
    # The principal point projects the optical axis to (ppx, ppy), pixel centres at integers.
    uv, _ = ours.camera(np.eye(4)).project(np.array([[0.0, 0.0, 1.0]]))
    np.testing.assert_allclose(uv[0], [intr.ppx, intr.ppy], atol=1e-4)
    # rs2_project_point_to_pixel agrees with aimbot's projection for a zero-distortion stream.
    point = [0.1, -0.05, 0.8]
    np.testing.assert_allclose(ours.camera(np.eye(4)).project(np.array([point]))[0][0],
                               rs.rs2_project_point_to_pixel(intr, point), atol=1e-3)  # fmt: skip
