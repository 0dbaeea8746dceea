"""Observation dicts: end-effector, open rules, metric depth, cameras from raw MuJoCo structs, errors."""

from __future__ import annotations

import numpy as np
import pytest

import aimbot
import aimbot.sim as sim
from aimbot.errors import InputError

# Holds on robosuite 1.4 (LIBERO's, in .venv-libero) and 1.5: runs in both environments.
pytestmark = pytest.mark.sim_both


OBS = {
    "robot0_eef_pos": np.array([0.1, -0.2, 1.0]),
    "robot0_eef_quat": np.array([1.0, 0.0, 0.0, 0.0]),  # xyzw: 180 degrees about x, gripper +z points down
    "robot0_gripper_qpos": np.array([0.039, -0.039]),
}


def test_ee_from_obs_reads_robosuite_keys() -> None:
    ee = sim.ee_from_obs(OBS)
    np.testing.assert_allclose(ee.position, OBS["robot0_eef_pos"])
    np.testing.assert_allclose(ee.rotation @ [0, 0, 1], [0, 0, -1], atol=1e-12)
    assert ee.is_open is True
    assert ee.gripper_width_m == pytest.approx(0.078)


def test_open_rules() -> None:
    assert sim.ee_from_obs(OBS, open_rule=0.08).is_open is False
    assert sim.ee_from_obs(OBS, open_rule=sim.WidthOpenRule(0.05)).is_open is True
    assert sim.ee_from_obs(OBS, open_rule=lambda obs: False).is_open is False
    with pytest.raises(InputError, match="open_rule"):
        sim.ee_from_obs(OBS, open_rule="wide")  # type: ignore[arg-type]


def test_ee_from_obs_batched_frames() -> None:
    frames = 4
    obs = {k: np.repeat(v[None], frames, axis=0) for k, v in OBS.items()}
    obs["robot0_gripper_qpos"] = np.array([[0.04, -0.04], [0.01, -0.01], [0.03, -0.035], [0.0, 0.0]])
    ee = sim.ee_from_obs(obs)
    assert ee.position.shape == (frames, 3)
    np.testing.assert_array_equal(ee.is_open, [True, False, True, False])
    np.testing.assert_allclose(ee.gripper_width_m, [0.08, 0.02, 0.065, 0.0])


def test_missing_key_names_it_and_the_fix() -> None:
    obs = dict(OBS)
    del obs["robot0_gripper_qpos"]
    with pytest.raises(InputError, match=r"robot0_gripper_qpos.*prefix"):
        sim.ee_from_obs(obs)


def test_default_views_pick_cameras_with_depth() -> None:
    obs = {
        "agentview_image": 0,
        "agentview_depth": 0,
        "robot0_eye_in_hand_image": 0,
        "robot0_eye_in_hand_depth": 0,
        "sideview_image": 0,  # no depth: cannot be augmented
    }
    assert sim.default_views(obs) == {"agentview": "fixed", "robot0_eye_in_hand": "wrist"}


class FakeStat:
    extent = 2.0


class FakeMap:
    znear = 0.01
    zfar = 50.0


class FakeVis:
    map = FakeMap()


class FakeModel:
    stat = FakeStat()
    vis = FakeVis()
    cam_fovy = np.array([45.0])


class FakeData:
    cam_xmat = np.eye(3).reshape(1, 9)
    cam_xpos = np.zeros((1, 3))


def test_metric_depth_conversion_clips_and_keeps_holes() -> None:
    near, far = 0.02, 100.0
    z = np.array([[0.5, 1.0], [3.0, 99.0]], dtype=np.float64)
    buffer = (1 - near / z) / (1 - near / far)  # inverse of the OpenGL perspective depth
    buffer = np.concatenate([buffer, [[1.0 + 1e-6, np.nan]]]).astype(np.float32)[..., None]
    depth = sim.metric_depth(buffer, sim=(FakeModel(), FakeData()))
    assert depth.dtype == np.float32 and depth.shape == (3, 2)
    np.testing.assert_allclose(depth[:2], z, rtol=2e-4)
    assert depth[2, 0] == pytest.approx(far, rel=1e-4)  # values just above 1 (EGL) clip to far
    assert np.isnan(depth[2, 1])
    with pytest.raises(InputError, match="depth_buffer"):
        sim.metric_depth(np.zeros((4, 4), dtype=np.uint16), sim=(FakeModel(), FakeData()))
    # The old order, simulation first, still works and says which form replaces it.
    with pytest.warns(DeprecationWarning, match=r"call metric_depth\(depth_buffer, sim=sim\)"):
        old = sim.metric_depth((FakeModel(), FakeData()), buffer)
    np.testing.assert_array_equal(old, depth)


def test_sim_argument_errors() -> None:
    with pytest.raises(InputError, match="sim"):
        sim.camera_from_sim(object(), "agentview", 8, 8)


def test_camera_from_raw_mujoco_pair_converts_axes() -> None:
    mujoco = pytest.importorskip("mujoco", reason="mujoco (aimbot[sim]) is not installed")
    xml = """<mujoco><worldbody>
      <camera name="cam" pos="0 0 1" xyaxes="1 0 0 0 1 0" fovy="60"/>
      <geom type="sphere" size="0.01" pos="0.1 0.05 0"/>
    </worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    camera = sim.camera_from_sim((model, data), "cam", 80, 64)
    # The MuJoCo camera looks along its -z (down at the origin); +y of the picture is world +y (up in it).
    np.testing.assert_allclose(camera.K, aimbot.intrinsics_from_fov(60.0, 80, 64))
    uv, z = camera.project(np.array([[0.1, 0.05, 0.0]]))
    f = camera.K[0, 0]
    np.testing.assert_allclose(z, [1.0])
    np.testing.assert_allclose(uv[0], [(80 - 1) / 2 + f * 0.1, (64 - 1) / 2 - f * 0.05])
    with pytest.raises(InputError, match="camera_name.*cam"):
        sim.camera_from_sim((model, data), "nope", 80, 64)


def test_make_env_seed_makes_the_scene_reproducible() -> None:
    """robosuite 1.5 draws Lift's cube size from its own generator, unseeded unless make_env passes the seed."""
    pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")
    from simkit import make_env

    sizes = []
    for _ in range(2):
        env = make_env("Lift")
        sizes.append(np.array(env.sim.model.geom_size[env.sim.model.geom_name2id(env.cube.visual_geoms[0])]))
        env.close()
    np.testing.assert_array_equal(sizes[0], sizes[1])


def test_aimbot_libero_preset_and_open_rule_hold_the_official_values() -> None:
    """The official AimBot LIBERO rendering's published values (see docs/sim.md for what differs)."""
    from aimbot.sim.obs import aimbot_libero_open_rule

    style = aimbot.Style.preset("aimbot_libero")
    assert (style.line_open.as_rgb(), style.line_closed.as_rgb()) == ((0, 255, 0), (255, 0, 255))
    assert (style.dot_open.as_rgb(), style.dot_closed.as_rgb(), style.dot_radius_px) == ((255, 0, 0), (0, 0, 255), 3)
    assert style.line_width_px == 1 and style.reference_size_px == 256 and style.rotate_with_roll
    # arm length max((0.4 - z) * 50, 0) + 20: 20 px at and beyond 0.4 m, 40 px at 0 m, linear between
    assert (style.reticle_min_length_px, style.reticle_max_length_px, style.max_surface_distance_m) == (20, 40, 0.4)
    assert (style.trace.step_m, style.trace.tolerance, style.trace.depth_epsilon_m) == (0.01, 18, 0.0)
    qpos = np.array([[0.036, -0.036], [0.036, -0.034], [0.02, -0.02]])
    assert aimbot_libero_open_rule({"robot0_gripper_qpos": qpos}).tolist() == [True, False, False]


def test_official_open_rule_by_name_and_by_style() -> None:
    from aimbot.sim.obs import FINGER_QPOS_OPEN_RULE, aimbot_libero_open_rule, open_rule_for_style
    from aimbot.sim.wrappers import AugmentConfig, ObservationAugmenter

    assert open_rule_for_style("official_libero") == FINGER_QPOS_OPEN_RULE == "finger_qpos"
    assert open_rule_for_style(aimbot.PRESETS["official_libero"]) == "finger_qpos"
    assert open_rule_for_style("default") == open_rule_for_style(None) == "action"
    assert open_rule_for_style("official_libero+trajectory") == "finger_qpos"  # a stack: its core style's rule
    assert open_rule_for_style(aimbot.cues.cue_preset("trajectory+official_libero")) == "finger_qpos"
    assert open_rule_for_style("default+trajectory") == "action"
    ObservationAugmenter(AugmentConfig(open_rule="finger_qpos"))  # accepted
    with pytest.raises(InputError, match='open_rule: is \'fingers\'; pass "action", "finger_qpos"'):
        ObservationAugmenter(AugmentConfig(open_rule="fingers"))
    with pytest.raises(InputError, match="gripper_qpos'\\]: has shape \\(3,\\)"):
        aimbot_libero_open_rule({"robot0_gripper_qpos": np.zeros(3)})
    with pytest.raises(InputError, match="obs\\['robot0_gripper_qpos'\\]: missing"):
        aimbot_libero_open_rule({})


def test_augment_obs_reads_the_commanded_gripper_from_the_env() -> None:
    """The "action" rule without a wrapper, on robosuite 1.4 and 1.5: open after a reset, then the sign of the last
    commanded gripper action, as the env's robot recorded it (``robots[0].recent_actions``)."""
    pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")
    from simkit import make_env

    from aimbot.sim.obs import last_gripper_action

    env = make_env("Lift")
    try:
        obs = env.reset()
        assert last_gripper_action(env) is None
        views = {"agentview": "fixed"}
        drawn = sim.augment_obs(env, obs, views)["agentview_image"]
        assert np.array_equal(drawn, sim.augment_obs(env, obs, views, open_rule=lambda _o: True)["agentview_image"])
        for gripper, is_open in ((1.0, False), (-1.0, True)):
            obs, *_ = env.step(np.array([0, 0, 0, 0, 0, 0, gripper]))
            assert last_gripper_action(env) == gripper
            drawn = sim.augment_obs(env, obs, views)["agentview_image"]
            expected = sim.augment_obs(env, obs, views, open_rule=lambda _o, o=is_open: o)["agentview_image"]
            other = sim.augment_obs(env, obs, views, open_rule=lambda _o, o=is_open: not o)["agentview_image"]
            assert np.array_equal(drawn, expected) and not np.array_equal(drawn, other)
    finally:
        env.close()
    with pytest.raises(InputError, match=r"^open_rule: is 'action' .* keeps no robots\[0\]\.recent_actions"):
        last_gripper_action(object())
