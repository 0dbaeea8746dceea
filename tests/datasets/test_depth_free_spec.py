"""A camera without depth in a dataset spec: depth = "plane:z=..." makes the plane's depth from the camera."""

import numpy as np
import pytest

import aimbot
from aimbot import synthetic
from aimbot.datasets.episode import Episode, FeatureInfo
from aimbot.datasets.spec import SpecError, check_spec, episode_inputs, parse_spec, reorient
from aimbot.depth_free import Plane, plane_depth

H, W, T = 48, 64, 3


def plane_spec(depth="plane:z=0", **extra):
    camera = synthetic.fixed_camera(W, H)
    return parse_spec({
        "cameras": {"front": {
            "rgb": "front_image", "depth": depth, "K": camera.K.tolist(), "orientation": "flip_vertical",
            "cam_from_world": camera.cam_from_world.tolist(), **extra,
        }},
        "end_effector": {"position": "state[0:3]", "rotation": "state[3:7]", "rotation_convention": "quat_xyzw"},
        "gripper": {"key": "grip", "open_when": "above", "threshold": 0.5},
    })  # fmt: skip


def episode():
    camera = synthetic.fixed_camera(W, H)
    rgb, _ = synthetic.Scene().render(camera)
    ees = [synthetic.gripper_pose(position=(0.05 - 0.02 * t, -0.15, 0.15), tilt_deg=0.0) for t in range(T)]
    columns = {
        "front_image": reorient(np.stack([rgb] * T), "flip_vertical").copy(),
        "state": np.stack([np.r_[e.position, e.quat] for e in ees]),
        "grip": np.ones(T),
    }
    return Episode(0, columns), camera, ees


def test_plane_depth_spec_draws_as_the_plane_depth_would():
    ep, camera, ees = episode()
    spec = plane_spec()
    features = {
        key: FeatureInfo(str(value.dtype), value.shape[1:], "image" if value.ndim == 4 else "state")
        for key, value in ep.columns.items()
    }
    assert check_spec(spec, features) == []
    cams, ee = episode_inputs(spec, ep)
    front = cams["front"]
    expected_depth = plane_depth(camera, Plane.horizontal(0.0))
    assert front.depth.shape == (T, H, W)
    np.testing.assert_array_equal(front.depth[1], expected_depth)  # upright, like the rgb it is used with
    drawn = aimbot.render_batch(front.rgb, front.depth, front.camera, ee, kind="fixed")
    for t in range(T):
        one = aimbot.shooting_line(front.rgb[t], expected_depth, camera, ees[t])
        np.testing.assert_array_equal(drawn[t], one)


def test_bad_plane_specs_are_spec_errors():
    with pytest.raises(SpecError, match="cameras.front.depth.*plane"):
        plane_spec("plane:q=1")
    with pytest.raises(SpecError, match="depth_scale"):
        plane_spec("plane:z=0", depth_scale=0.001)
