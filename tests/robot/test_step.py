"""The per-observation robot step and the depth-images baseline."""

import numpy as np
import pytest

from aimbot import EndEffector, reticle, shooting_line
from aimbot.errors import InputError
from aimbot.robot.calibration import calibration_from_dict
from aimbot.robot.depth_images import DepthImageConfig, add_depth_views, depth_to_gray
from aimbot.robot.step import augment_robot_frame

from .conftest import plane_depth


def test_step_matches_core_calls_and_reads_uint16(cell):
    calibration = calibration_from_dict(cell.calibration_dict())
    ee = EndEffector.from_matrix(cell.world_from_ee, is_open=True)
    rgb, depth_m, depth_u16 = {}, {}, {}
    for name in calibration.names:
        camera = calibration.camera(name, cell.world_from_ee)
        rgb[name] = np.full((camera.height, camera.width, 3), 70, dtype=np.uint8)
        depth_m[name] = plane_depth(camera).astype(np.float32)
        depth_u16[name] = np.nan_to_num(np.round(depth_m[name] / 0.001)).astype(np.uint16)
    out = augment_robot_frame(calibration, rgb, depth_u16, ee, depth_scale=0.001)
    assert set(out.images) == set(calibration.names) and not out.errors
    for name in calibration.names:
        camera = calibration.camera(name, ee.world_from_ee)  # the pose the step function uses
        draw = shooting_line if calibration.kind(name) == "fixed" else reticle
        expected = draw(rgb[name], depth_u16[name], camera, ee, depth_scale=0.001)
        np.testing.assert_array_equal(out.images[name], expected)
        assert (out.images[name] != rgb[name]).any()
        assert (rgb[name] == 70).all()
    # Metric float depth gives the same stop distances as uint16 millimetres (to the 5 mm ray step).
    metric = augment_robot_frame(calibration, rgb, depth_m, ee)
    for name in calibration.names:
        assert abs(metric.traces[name].distance_m - out.traces[name].distance_m) <= 0.005 + 1e-9
    # The ray hits the table where the plane is: 0.415 m below the EE along its pointing axis.
    height = cell.world_from_ee[2, 3] / -cell.world_from_ee[2, 2]
    assert out.traces["wrist"].distance_m == pytest.approx(height, abs=0.011)
    with pytest.raises(InputError, match="wrist"):
        augment_robot_frame(
            calibration, rgb, {k: v for k, v in depth_u16.items() if k != "wrist"}, ee, depth_scale=0.001
        )


def test_depth_to_gray_ramp_and_holes():
    depth = np.array([[0, 100, 200, 1500, 3000]], dtype=np.uint16)
    gray = depth_to_gray(depth, DepthImageConfig(near_m=0.1, far_m=1.5, depth_scale=0.001))
    assert gray.shape == (1, 5, 3) and gray.dtype == np.uint8
    np.testing.assert_array_equal(gray[0, :, 0], [0, 255, round(255 * 1.3 / 1.4), 0, 0])
    flipped = depth_to_gray(depth.astype(np.float32) / 1000, DepthImageConfig(near_is_bright=False, hole_value=9))
    np.testing.assert_array_equal(flipped[0, :, 1], [9, 0, round(255 * 0.1 / 1.4), 255, 255])
    obs = {"cam": np.zeros((1, 5, 3), np.uint8), "cam_depth": depth}
    out = add_depth_views(obs, {"cam": "cam_depth"})
    assert set(out) == {"cam", "cam_depth", "cam_depth_image"} and set(obs) == {"cam", "cam_depth"}
    with pytest.raises(InputError, match="near_m"):
        DepthImageConfig(near_m=2.0, far_m=1.0)
    with pytest.raises(InputError, match="missing"):
        add_depth_views(obs, {"cam": "missing"})
