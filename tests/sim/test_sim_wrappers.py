"""Closed-loop wrappers: robosuite's GymWrapper + gymnasium ObservationWrapper, and the LIBERO-style env."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")
pytest.importorskip("gymnasium", reason="gymnasium (aimbot[sim]) is not installed")

import aimbot.sim as sim  # noqa: E402
from aimbot.errors import InputError  # noqa: E402
from aimbot.sim.libero import RobosuiteLiberoEnv  # noqa: E402
from aimbot.sim.wrappers import AimBotObservationWrapper, AugmentConfig, LiberoAimBotEnv  # noqa: E402

IMAGES = ("agentview_image", "robot0_eye_in_hand_image")


@pytest.fixture(scope="module")
def robosuite_env():
    from simkit import make_env

    env = make_env("Lift")
    yield env
    env.close()


def current_obs(env) -> dict:
    """All current observable values of a robosuite env (what the GymWrapper filtered from)."""
    return {name: o.obs for name, o in env._observables.items() if o.is_enabled() and o.is_active()}


def test_gym_observation_wrapper_augments_only_the_images(robosuite_env) -> None:
    from robosuite.wrappers import GymWrapper

    # The GymWrapper keeps only these keys: end-effector and depth are read from the env's observables.
    gym_env = GymWrapper(robosuite_env, keys=[*IMAGES, "robot0_eef_pos"], flatten_obs=False)
    wrapped = AimBotObservationWrapper(gym_env)
    assert wrapped.observation_space == gym_env.observation_space
    obs, _ = wrapped.reset(seed=0)
    assert set(obs) == set(gym_env.keys)
    full = current_obs(robosuite_env)
    # Before any action the gripper counts as open (augment_obs reads the same from the freshly reset env).
    expected = sim.augment_obs(robosuite_env, full)
    for key in IMAGES:
        assert np.array_equal(obs[key], expected[key])
        assert not np.array_equal(obs[key], full[key])
    assert obs["robot0_eef_pos"] is full["robot0_eef_pos"]
    for gripper, is_open in ((1.0, False), (-1.0, True)):
        obs, _, _, _, _ = wrapped.step(np.array([0, 0, 0, 0, 0, 0, gripper]))
        full = current_obs(robosuite_env)
        expected = sim.augment_obs(robosuite_env, full, open_rule=lambda _obs, o=is_open: o)
        other = sim.augment_obs(robosuite_env, full, open_rule=lambda _obs, o=is_open: not o)
        assert np.array_equal(obs["agentview_image"], expected["agentview_image"])
        assert not np.array_equal(obs["agentview_image"], other["agentview_image"])  # line colour differs


def test_gym_wrapper_refuses_flattened_observations(robosuite_env) -> None:
    from robosuite.wrappers import GymWrapper

    with pytest.raises(InputError, match="flatten_obs=False"):
        AimBotObservationWrapper(GymWrapper(robosuite_env, keys=list(IMAGES), flatten_obs=True))


@pytest.mark.sim_both  # the GymWrapper tests need robosuite 1.5 (1.4's GymWrapper is built on the old gym)
def test_libero_wrapper_keeps_keys_and_augments_every_observation() -> None:
    raw_env = RobosuiteLiberoEnv("Lift", resolution=64)
    env = LiberoAimBotEnv(raw_env, AugmentConfig(views={"agentview": "fixed", "robot0_eye_in_hand": "wrist"}))
    try:
        env.seed(0)
        raw_first = raw_env.reset()
        state = raw_env.get_sim_state()
        obs = env.set_init_state(state)
        assert set(obs) == set(raw_first)
        raw = raw_env.set_init_state(state)
        for key in IMAGES:
            assert obs[key].shape == raw[key].shape and obs[key].dtype == np.uint8
            assert not np.array_equal(obs[key], raw[key])
        obs, reward, done, info = env.step([0, 0, 0, 0, 0, 0, -1])
        assert isinstance(done, bool) and not done and isinstance(info, dict)
        expected = sim.augment_obs(raw_env, current_obs(raw_env.env), open_rule=lambda _obs: True)
        for key in IMAGES:
            assert np.array_equal(obs[key], expected[key])
        assert env.sim is raw_env.sim  # other attributes pass through
    finally:
        env.close()


def test_a_freshly_reset_lift_gets_the_open_cue(robosuite_env) -> None:
    """augment_obs and the wrappers share one default gripper rule: open right after a reset (robosuite's gripper
    starts open, 0.042 m wide, which the 6 cm width rule called closed), then the last commanded action."""
    from robosuite.wrappers import GymWrapper

    obs = robosuite_env.reset()
    drawn = sim.augment_obs(robosuite_env, obs)
    as_open = sim.augment_obs(robosuite_env, obs, open_rule=lambda _obs: True)
    as_closed = sim.augment_obs(robosuite_env, obs, open_rule=lambda _obs: False)
    for key in IMAGES:
        assert np.array_equal(drawn[key], as_open[key]), key
    assert not np.array_equal(drawn["agentview_image"], as_closed["agentview_image"])  # the closed colour differs
    wrapped = AimBotObservationWrapper(GymWrapper(robosuite_env, keys=list(IMAGES), flatten_obs=False))
    reset_obs, _ = wrapped.reset(seed=0)
    full = current_obs(robosuite_env)
    opened = sim.augment_obs(robosuite_env, full, open_rule=lambda _obs: True)
    assert np.array_equal(reset_obs["agentview_image"], opened["agentview_image"])
    # After a step, augment_obs reads the commanded gripper action from the env, as the wrappers record it.
    stepped, _, _, _, _ = wrapped.step(np.array([0, 0, 0, 0, 0, 0, 1.0]))  # +1 closes
    full = current_obs(robosuite_env)
    assert np.array_equal(stepped["agentview_image"], sim.augment_obs(robosuite_env, full)["agentview_image"])
    closed = sim.augment_obs(robosuite_env, full, open_rule=lambda _obs: False)
    assert np.array_equal(stepped["agentview_image"], closed["agentview_image"])


def test_the_views_error_names_the_views_parameter(robosuite_env) -> None:
    obs = robosuite_env.reset()
    no_cameras = {key: value for key, value in obs.items() if not key.endswith(("_image", "_depth"))}
    with pytest.raises(InputError, match=r"^views: .*pass views=\{"):
        sim.augment_obs(robosuite_env, no_cameras)


def test_a_cue_out_of_view_is_counted_and_warned_once(robosuite_env) -> None:
    """An end-effector outside a camera's view leaves that image as it was, not silently: augment_obs warns (once
    per camera) and the augmenter counts the frames per camera."""
    from aimbot.sim.obs import UndrawnCueWarning
    from aimbot.sim.wrappers import ObservationAugmenter

    obs = robosuite_env.reset()
    away = {**obs, "robot0_eef_pos": obs["robot0_eef_pos"] + np.array([0.0, 0.0, -10.0])}  # ten metres under the floor
    views = {"agentview": "fixed"}
    with pytest.warns(UndrawnCueWarning, match="no cue drawn on camera 'agentview'"):
        drawn = sim.augment_obs(robosuite_env, away, views)
    assert np.array_equal(drawn["agentview_image"], obs["agentview_image"])
    augmenter = ObservationAugmenter(AugmentConfig(views=views))
    with pytest.warns(UndrawnCueWarning):
        for _ in range(3):
            augmenter(robosuite_env, away)
        augmenter(robosuite_env, obs)
    assert augmenter.undrawn_frames == {"agentview": 3} and augmenter.frames == 4
