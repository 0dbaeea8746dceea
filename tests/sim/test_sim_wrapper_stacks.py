"""Cue stacks in the closed-loop wrappers: the trajectory follows the episode's end-effector positions, the
chunk cue previews the chunk given to ``set_chunk``, and both are forgotten at reset."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")

import aimbot  # noqa: E402
import aimbot.sim as sim  # noqa: E402
from aimbot.errors import InputError  # noqa: E402
from aimbot.sim.libero import RobosuiteLiberoEnv  # noqa: E402
from aimbot.sim.obs import resolve_orientation, views_from_obs  # noqa: E402
from aimbot.sim.wrappers import AugmentConfig, LiberoAimBotEnv  # noqa: E402

pytestmark = pytest.mark.sim_both

VIEWS = {"agentview": "fixed", "robot0_eye_in_hand": "wrist"}
IMAGES = ("agentview_image", "robot0_eye_in_hand_image")
MOVE = np.array([1.0, 1.0, 0.0, 0, 0, 0, -1.0])  # OSC delta: towards the agentview camera and sideways


@pytest.fixture(scope="module")
def raw_env():
    env = RobosuiteLiberoEnv("Lift", resolution=96)
    env.seed(0)
    yield env
    env.close()


def raw_obs(env) -> dict:
    inner = env.env
    return {name: o.obs for name, o in inner._observables.items() if o.is_enabled() and o.is_active()}


def test_trajectory_follows_the_end_effector_and_resets(raw_env) -> None:
    env = LiberoAimBotEnv(raw_env, AugmentConfig(views=VIEWS, style="trajectory", open_rule=0.02))
    obs = env.reset()
    first = raw_obs(raw_env)
    for key in IMAGES:  # no past positions yet: the trajectory alone draws nothing
        assert np.array_equal(obs[key], first[key])
    positions = [first["robot0_eef_pos"].copy()]
    for _ in range(5):
        obs, _, _, _ = env.step(MOVE)
        positions.append(raw_obs(raw_env)["robot0_eef_pos"].copy())
    now = raw_obs(raw_env)
    assert np.linalg.norm(positions[-1] - positions[0]) > 0.03  # the gripper really moved
    # The same frame drawn by the library from the positions this test recorded: the wrapper's history is
    # exactly the episode's past end-effector positions.
    expected = sim.augment_obs(raw_env, now, VIEWS, "trajectory", open_rule=0.02,
                               inputs=aimbot.CueInputs(history=np.array(positions[:-1])))  # fmt: skip
    for key in IMAGES:
        assert np.array_equal(obs[key], expected[key])
    # And those pixels turn towards the cue's colour where the past path projects (segment midpoints; the
    # oldest segments fade to 0.15 opacity, the gripper hides some).
    orientation = resolve_orientation(None)
    view = views_from_obs(raw_env, now, {"agentview": "fixed"}, orientation)["agentview"]
    upright = np.asarray(orientation.to_top_down(obs["agentview_image"])).astype(int)
    raw_upright = np.asarray(orientation.to_top_down(now["agentview_image"])).astype(int)
    cyan = np.array(aimbot.cues.CYAN.as_rgb())
    gains = []
    for a, b in zip(positions[:-1], positions[1:], strict=True):
        uv, z = view.camera.project((a + b) / 2)
        assert float(np.asarray(z).reshape(-1)[0]) > 0
        col, row = (int(round(float(x))) for x in np.asarray(uv).reshape(2))
        window = np.s_[row - 1 : row + 2, col - 1 : col + 2]
        distance = np.abs(upright[window] - cyan).sum(-1).min()
        gains.append(int(np.abs(raw_upright[window] - cyan).sum(-1).min() - distance))
    assert sum(gain > 60 for gain in gains) >= 2, gains
    obs = env.reset()  # a new episode: the trajectory starts again
    for key in IMAGES:
        assert np.array_equal(obs[key], raw_obs(raw_env)[key])


def test_chunk_preview_draws_the_given_chunk_until_reset(raw_env) -> None:
    env = LiberoAimBotEnv(raw_env, AugmentConfig(views=VIEWS, style="chunk_osc", open_rule=0.02))
    env.reset()
    chunk = np.tile(MOVE, (6, 1))
    env.set_chunk(chunk)
    obs, _, _, _ = env.step(np.zeros(7))
    now = raw_obs(raw_env)
    expected = sim.augment_obs(raw_env, now, VIEWS, "chunk_osc", open_rule=0.02,
                               inputs=aimbot.CueInputs(chunk=chunk))  # fmt: skip
    assert not np.array_equal(obs["agentview_image"], now["agentview_image"])
    for key in IMAGES:
        assert np.array_equal(obs[key], expected[key])
    obs = env.reset()
    assert np.array_equal(obs["agentview_image"], raw_obs(raw_env)["agentview_image"])
    with pytest.raises(InputError, match="chunk"):
        env.set_chunk(np.zeros((4, 2)))


def test_wrapper_refuses_bad_stack_settings(raw_env) -> None:
    with pytest.raises(InputError, match="style"):
        LiberoAimBotEnv(raw_env, AugmentConfig(style="default+nope"))
    with pytest.raises(InputError, match="history_length"):
        LiberoAimBotEnv(raw_env, AugmentConfig(style="default+trajectory", history_length=0))
    with pytest.raises(InputError, match="world_from_base"):
        LiberoAimBotEnv(raw_env, AugmentConfig(style="default+chunk", world_from_base=np.eye(3)))


def test_libero_eval_loop_previews_the_rest_of_each_chunk(tmp_path) -> None:
    from aimbot.sim.libero import EvalConfig, EvalTask, run_episode

    class RecordingEnv:
        """The env interface run_episode drives; records what the chunk cue would preview at each step."""

        def __init__(self) -> None:
            self.previews: list[np.ndarray] = []
            self.actions: list[list[float]] = []

        def reset(self) -> dict:
            return {}

        def set_init_state(self, state) -> dict:
            return {}

        def set_chunk(self, chunk) -> None:
            self.previews.append(np.array(chunk))

        def step(self, action):
            self.actions.append(action)
            return {}, 0.0, False, {}

    chunk = np.arange(4 * 7, dtype=np.float64).reshape(4, 7)
    env = RecordingEnv()
    task = EvalTask("robosuite", 0, "lift", "lift the cube", lambda: env, [np.zeros(1)], 5)
    config = EvalConfig(tmp_path, replan_steps=3, num_steps_wait=0, check_layout=False, save_videos=False)
    run_episode(env, task, 0, lambda element: chunk, config, lambda obs, text: {}, None)
    # Three actions of the first chunk, then a new chunk: each step previews what the chunk has left.
    assert [len(p) for p in env.previews] == [3, 2, 1, 3, 2]
    assert np.array_equal(env.previews[0], chunk[1:]) and np.array_equal(env.previews[3], chunk[1:])
    assert env.actions[0] == chunk[0].tolist()
