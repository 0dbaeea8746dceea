"""The scripted LIBERO expert on a real LIBERO scene, and the replay of its recorded demos through
``aimbot libero-eval`` behind a loopback openpi websocket server (LIBERO venv: ``make test-libero``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from aimbot.errors import InputError
from aimbot.sim.libero import LIBERO_DUMMY_ACTION
from aimbot.sim.libero_cli import _indices
from aimbot.sim.libero_expert import ReplayPolicy, goal_objects

TASK = ("libero_object", 0)  # pick up the alphabet soup and place it in the basket


def test_replay_policy_serves_each_episode_in_chunks_then_the_next() -> None:
    dummy = np.array(LIBERO_DUMMY_ACTION)
    first = np.vstack([dummy, dummy, np.arange(35.0).reshape(5, 7)])
    second = np.vstack([dummy, dummy, np.full((1, 7), 9.0)])
    policy = ReplayPolicy([first, second], chunk=3, skip=2)
    served = [policy({})["actions"] for _ in range(3)]
    assert [a.shape[0] for a in served] == [3, 2, 1]
    np.testing.assert_array_equal(np.vstack(served[:2]), first[2:])
    np.testing.assert_array_equal(served[2], second[2:])
    with pytest.raises(InputError, match="more than its 2 episodes"):
        policy({})
    with pytest.raises(InputError, match="dummy actions"):
        ReplayPolicy([np.ones((4, 7))], skip=2)


def test_goal_objects_reads_the_bddl_goal_and_refuses_others() -> None:
    class Env:
        parsed_problem = {"goal_state": [["In", "milk_1", "basket_1_contain_region"]]}

    assert goal_objects(Env()) == ("milk_1", "basket_1")
    Env.parsed_problem = {"goal_state": [["Open", "drawer_1"]]}
    with pytest.raises(InputError, match="one \\(On obj target\\)"):
        goal_objects(Env())


def test_state_indices_parse() -> None:
    assert _indices("0-3,7") == [0, 1, 2, 3, 7]


@pytest.mark.libero
@pytest.mark.slow  # the CI test below runs the expert too (libero-record exits 1 without a success)
def test_expert_solves_a_benchmark_initial_state_without_cameras() -> None:
    pytest.importorskip("libero", reason="LIBERO is not installed: run in .venv-libero (make test-libero)")
    from libero.libero import benchmark

    from aimbot.sim.libero_data import bddl_path
    from aimbot.sim.libero_expert import make_physics_env, run_expert

    states = benchmark.get_benchmark_dict()[TASK[0]]().get_task_init_states(TASK[1])
    env = make_physics_env(str(bddl_path(*TASK)))
    try:
        episode = run_expert(env, states[1], max_steps=250)
    finally:
        env.close()
    assert episode.success
    assert episode.actions.shape[1] == 7 and len(episode.actions) < 10 + 250
    np.testing.assert_array_equal(episode.actions[:10], np.tile(LIBERO_DUMMY_ACTION, (10, 1)))
    assert np.abs(episode.actions).max() <= 1.0


@pytest.mark.libero
def test_recorded_demo_replayed_through_openpi_server_scores_its_success(tmp_path: Path) -> None:
    """`aimbot libero-record` writes LIBERO's layout; `aimbot libero-eval --replay` plays it back over the
    websocket protocol in the real scene, with AimBot cues drawn, and scores the recorded success."""
    pytest.importorskip("libero", reason="LIBERO is not installed: run in .venv-libero (make test-libero)")
    pytest.importorskip("websockets", reason="websockets (aimbot[robot]) is not installed")
    import h5py

    from aimbot.cli import main

    demos = tmp_path / "demos"
    assert main(["libero-record", "--task", "libero_object:0", "--states", "0", "--resolution", "32",
                 "--out", str(demos), "--no-progress"]) == 0  # fmt: skip
    path = demos / "libero_object" / "pick_up_the_alphabet_soup_and_place_it_in_the_basket_demo.hdf5"
    with h5py.File(path, "r") as f:
        assert f["data"].attrs["num_demos"] == 1
        demo = f["data/demo_0"]
        assert demo["obs/agentview_rgb"].shape[1:] == (32, 32, 3)
        assert demo["actions"].shape == (demo.attrs["num_samples"], 7) and demo["dones"][-1] == 1
        recorded_steps = demo.attrs["num_samples"] - 10  # less the settle steps the eval loop runs itself
    out = tmp_path / "eval"
    assert main(["libero-eval", "--task", "libero_object:0", "--replay", str(path), "--trials", "1",
                 "--resolution", "32", "--out", str(out), "--no-progress"]) == 0  # fmt: skip
    summary = json.loads((out / "summary.json").read_text())
    assert summary["episodes"] == 1 and summary["successes"] == 1
    assert (summary["style"], summary["open_rule"]) == ("default", "action")
    record = json.loads(next((out / "libero_object").glob("*.json")).read_text())
    episode = record["episodes"][0]
    assert episode["success"] and episode["steps"] == recorded_steps
    assert Path(episode["video"]).stat().st_size > 0
