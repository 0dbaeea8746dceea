"""The official AimBot LIBERO rendering (style ``official_libero``, open rule ``finger_qpos``) on a real
LIBERO frame: libero_spatial task 0, its first benchmark initial state, one settle step, at 256x256 (the
size of the official renders, where the style's pixel sizes hold unscaled)."""

from __future__ import annotations

import numpy as np
import pytest

from official_source import (
    OFFICIAL_CONSTANTS,
    TIE_PX,
    distance,
    official_centre_sample,
    official_fixed_cue,
    official_inputs,
    official_march,
    official_wrist_cue,
    read_fixed,
    read_wrist,
)

pytestmark = pytest.mark.libero

RESOLUTION = 256


@pytest.fixture(scope="module")
def libero_frame():
    pytest.importorskip("libero", reason="LIBERO is not installed: run in .venv-libero (make test-libero)")
    from aimbot.sim.libero import LIBERO_DUMMY_ACTION, libero_tasks

    task = libero_tasks("libero_spatial", task_ids=[0], resolution=RESOLUTION, max_steps=1)[0]
    env = task.make_env()
    try:
        env.reset()
        env.set_init_state(task.initial_states[0])
        obs, _, _, _ = env.step(list(LIBERO_DUMMY_ACTION))
        yield env, obs
    finally:
        env.close()


def test_gripper_state_is_both_finger_joints_beyond_0_035(libero_frame):
    from aimbot.sim.obs import aimbot_libero_open_rule, ee_from_obs

    _, obs = libero_frame
    qpos = np.asarray(obs["robot0_gripper_qpos"])
    expected = bool(abs(qpos[0]) > 0.035 and abs(qpos[1]) > 0.035)
    assert bool(aimbot_libero_open_rule(obs)) is expected, qpos
    assert ee_from_obs(obs, open_rule=aimbot_libero_open_rule).is_open is expected
    # LIBERO's initial states hold the fingers at +-0.021 m; one "open" step moves them little: the official
    # rule still reads closed (the commanded action says open), and open from about the 6th settle step on
    assert not expected and 0.015 < abs(qpos[0]) < 0.035, qpos


def test_marches_follow_the_official_rules_on_real_depth(libero_frame):
    import aimbot
    from aimbot.sim.libero import LIBERO_CAMERAS
    from aimbot.sim.obs import aimbot_libero_open_rule, ee_from_obs, views_from_obs

    env, obs = libero_frame
    views = views_from_obs(env, obs, LIBERO_CAMERAS)
    ee = ee_from_obs(obs, open_rule=aimbot_libero_open_rule)
    checked = 0
    for preset in ("official_libero", "official_libero_regen"):
        config = aimbot.PRESETS[preset].trace
        for name, kind in (("agentview", "fixed"), ("robot0_eye_in_hand", "wrist")):
            view = views[name]
            result = aimbot.trace(view.depth, view.camera, ee, kind=kind, config=config)
            assert result.start_visible, name
            step, tolerance = config.step_for(kind), config.tolerance_for(kind)
            assert result.step_m == (0.01 if kind == "fixed" else 0.003)
            depth = np.asarray(view.depth, dtype=np.float64)
            limit = len(result.visible) + 5
            expected = official_march(depth, view.camera, ee.position, result.direction, step, tolerance, limit)
            assert result.visible.tolist() == expected.tolist(), (preset, name)
            checked += len(expected)
    assert checked > 80


def test_official_cues_on_the_libero_frame(libero_frame):
    import aimbot
    from aimbot.sim.libero import LIBERO_CAMERAS
    from aimbot.sim.obs import aimbot_libero_open_rule, augment_obs, ee_from_obs, views_from_obs
    from aimbot.sim.wrappers import AugmentConfig, LiberoAimBotEnv

    env, obs = libero_frame
    augmented = augment_obs(env, obs, LIBERO_CAMERAS, "official_libero", open_rule=aimbot_libero_open_rule)
    for name in LIBERO_CAMERAS:
        assert (augmented[f"{name}_image"] != obs[f"{name}_image"]).any(), name
    raw, fixed = obs["agentview_image"].astype(int), augmented["agentview_image"].astype(int)
    toward_green = (fixed[..., 1] > raw[..., 1]) & (fixed[..., 0] <= raw[..., 0]) & (fixed[..., 2] <= raw[..., 2])
    toward_magenta = (fixed[..., 1] < raw[..., 1]) & (fixed[..., 0] >= raw[..., 0]) & (fixed[..., 2] > raw[..., 2])
    is_open = bool(aimbot_libero_open_rule(obs))
    line, other = (toward_green, toward_magenta) if is_open else (toward_magenta, toward_green)
    assert line.sum() > 5 and not other.any(), is_open  # the 1 px line blends towards its colour
    dot = (255, 0, 0) if is_open else (0, 0, 255)
    assert np.all(fixed == dot, axis=-1).sum() >= 9  # the end-effector dot, radius 3
    # the wrist reticle: its arm length from the depth map at the centre's pixel, as the official law
    views = views_from_obs(env, obs, LIBERO_CAMERAS)
    wrist = views["robot0_eye_in_hand"]
    ee = ee_from_obs(obs, open_rule=aimbot_libero_open_rule)
    result = aimbot.trace(wrist.depth, wrist.camera, ee, kind="wrist", config=aimbot.PRESETS["official_libero"].trace)
    centre = official_centre_sample(result.visible)
    assert centre is not None
    col, row = (result.points_uv[centre] + 0.5).astype(int)
    assert 0.0 < float(np.asarray(wrist.depth)[row, col]) < 0.4  # the table is within the law's range
    # the wrapper with open_rule="finger_qpos" draws exactly the same images
    wrapped = LiberoAimBotEnv(
        env, AugmentConfig(views=dict(LIBERO_CAMERAS), style="official_libero", open_rule="finger_qpos")
    )
    again = wrapped.augmenter(env, obs)
    for name in LIBERO_CAMERAS:
        assert np.array_equal(again[f"{name}_image"], augmented[f"{name}_image"]), name


def test_presets_draw_every_cue_where_the_transcribed_source_does(libero_frame):
    """Both presets against the whole transcribed renderer at their constants, on the official inputs, every cue
    read off the drawings: the same pixels for the EE dot, line end, reticle centre and arm ends, the same
    colours (the source's pixel-edge ties broken upward as aimbot breaks them; as the source breaks them, and
    on 84 frames: benchmarks/bench_official_agreement.py)."""
    import aimbot
    from aimbot.sim.obs import aimbot_libero_open_rule, ee_from_obs, views_from_obs

    env, obs = libero_frame
    views = views_from_obs(env, obs, {"agentview": "fixed", "robot0_eye_in_hand": "wrist"})
    ee = ee_from_obs(obs, open_rule=aimbot_libero_open_rule)
    pose = (obs["robot0_eef_pos"], obs["robot0_eef_quat"], obs["robot0_gripper_qpos"])
    black = np.zeros((RESOLUTION, RESOLUTION, 3), np.uint8)
    _, fixed_depth, fixed_extrinsics, fixed_intrinsics = official_inputs(env, obs, "agentview")
    _, wrist_depth, wrist_extrinsics, wrist_intrinsics = official_inputs(env, obs, "robot0_eye_in_hand")
    for preset, (fixed_tolerance, wrist_tolerance, law_m) in OFFICIAL_CONSTANTS.items():
        style = aimbot.Style.preset(preset)
        fixed, wrist = views["agentview"], views["robot0_eye_in_hand"]
        ours = read_fixed(aimbot.shooting_line(black, fixed.depth, fixed.camera, ee, style=style))
        source = official_fixed_cue(black, fixed_depth, fixed_extrinsics, fixed_intrinsics, *pose, fixed_tolerance,
                                    TIE_PX)  # fmt: skip
        theirs = read_fixed(source.image)
        assert ours.line_end is not None and (ours.dot_rgb, ours.line_rgb) == (theirs.dot_rgb, theirs.line_rgb)
        assert distance(ours.dot, theirs.dot) == 0 and distance(ours.line_end, theirs.line_end) == 0, preset
        source = official_wrist_cue(black, wrist_depth, wrist_extrinsics, wrist_intrinsics, *pose, wrist_tolerance,
                                    law_m, TIE_PX)  # fmt: skip
        ours = read_wrist(aimbot.reticle(black, wrist.depth, wrist.camera, ee, style=style), source.theta)
        theirs = read_wrist(source.image, source.theta)
        assert ours.centre_rgb == theirs.centre_rgb and distance(ours.centre, theirs.centre) == 0, preset
        assert distance(ours.arm_ends, theirs.arm_ends) == 0, preset
