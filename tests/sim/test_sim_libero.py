"""The LIBERO evaluation loop, run on a robosuite scene with LIBERO's observation keys (CI), and on LIBERO
itself where its package and downloaded assets exist."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")
av = pytest.importorskip("av", reason="PyAV (aimbot[sim]) is not installed")

from aimbot.sim.demo import ScriptedGrasp  # noqa: E402
from aimbot.sim.libero import (  # noqa: E402
    EvalConfig,
    as_policy,
    evaluate,
    libero_tasks,
    openpi_libero_element,
    robosuite_tasks,
)

# Holds on robosuite 1.4 (LIBERO's, in .venv-libero) and 1.5: runs in both environments.
pytestmark = pytest.mark.sim_both


RESOLUTION = 64


@pytest.fixture(scope="module")
def lift_tasks():
    return robosuite_tasks(("Lift",), num_initial_states=2, resolution=RESOLUTION, max_steps=70)


def read_frames(path: str) -> list[np.ndarray]:
    with av.open(path) as container:
        return [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]


class RecordingPolicy:
    """openpi-style policy: ``infer(element) -> {"actions": (chunk, 7)}`` of zeros; records the requests."""

    def __init__(self, chunk: int = 10) -> None:
        self.chunk = chunk
        self.requests: list[dict] = []

    def infer(self, element: dict) -> dict:
        self.requests.append(element)
        return {"actions": np.zeros((self.chunk, 7))}


def test_loop_replans_every_k_steps_with_openpi_requests(tmp_path: Path, lift_tasks) -> None:
    policy = RecordingPolicy(chunk=10)
    max_steps, replan = 12, 5
    tasks = [type(lift_tasks[0])(**{**lift_tasks[0].__dict__, "max_steps": max_steps})]
    config = EvalConfig(out_dir=tmp_path, num_trials_per_task=2, replan_steps=replan, num_steps_wait=3)
    summary = evaluate(tasks, policy, config, progress=False)
    # 12 steps from chunks of which 5 are executed: queries at steps 0, 5, 10 -> 3 per episode.
    assert len(policy.requests) == 2 * 3
    request = policy.requests[0]
    assert set(request) == {"observation/image", "observation/wrist_image", "observation/state", "prompt"}
    assert request["observation/image"].shape == (224, 224, 3) and request["observation/image"].dtype == np.uint8
    assert request["observation/state"].shape == (8,)
    assert request["prompt"] == "lift the cube"
    assert summary["episodes"] == 2 and summary["successes"] == 0
    record = json.loads((tmp_path / "robosuite" / "00_Lift.json").read_text())
    assert [e["steps"] for e in record["episodes"]] == [max_steps, max_steps]
    assert record["success_rate"] == 0.0
    frames = read_frames(record["episodes"][0]["video"])
    assert len(frames) == max_steps + 1  # one per policy step plus the final observation
    assert frames[0].shape == (RESOLUTION, 2 * RESOLUTION, 3)
    assert json.loads((tmp_path / "summary.json").read_text())["episodes"] == 2
    assert (summary["style"], summary["open_rule"]) == ("default", "action")


def test_summary_names_the_official_style_and_its_gripper_rule(tmp_path: Path, lift_tasks) -> None:
    from aimbot.sim.libero import LIBERO_CAMERAS
    from aimbot.sim.wrappers import AugmentConfig

    tasks = [type(lift_tasks[0])(**{**lift_tasks[0].__dict__, "max_steps": 2})]
    augment = AugmentConfig(views=dict(LIBERO_CAMERAS), style="official_libero", open_rule="finger_qpos")
    config = EvalConfig(out_dir=tmp_path, num_trials_per_task=1, num_steps_wait=1, augment_config=augment,
                        save_videos=False)  # fmt: skip
    summary = evaluate(tasks, RecordingPolicy(), config, progress=False)
    assert (summary["style"], summary["open_rule"]) == ("official_libero", "finger_qpos")
    assert json.loads((tmp_path / "summary.json").read_text())["style"] == "official_libero"


def test_scripted_policy_succeeds_in_the_loop(tmp_path: Path, lift_tasks) -> None:
    """The same loop on Lift with a scripted grasp (single-action chunks): success ends the episode early."""
    controller = ScriptedGrasp()

    def make_element(obs, description):
        return {"obs": obs}

    def policy(element):
        return controller(element["obs"])  # one 7-vector: a chunk of one

    config = EvalConfig(out_dir=tmp_path, num_trials_per_task=1, replan_steps=5, num_steps_wait=10, save_videos=False)
    summary = evaluate(lift_tasks, policy, config, make_element=make_element, progress=False)
    record = json.loads((tmp_path / "robosuite" / "00_Lift.json").read_text())
    assert summary["successes"] == 1, record
    assert record["episodes"][0]["steps"] < 70
    assert record["episodes"][0]["video"] is None


def test_openpi_element_rotates_like_openpi() -> None:
    obs = {
        "agentview_image": np.arange(4 * 6 * 3, dtype=np.uint8).reshape(4, 6, 3),
        "robot0_eye_in_hand_image": np.zeros((4, 6, 3), np.uint8),
        "robot0_eef_pos": np.array([1.0, 2.0, 3.0]),
        "robot0_eef_quat": np.array([0.0, 0.0, 0.0, 1.0]),
        "robot0_gripper_qpos": np.array([0.04, -0.04]),
    }
    element = openpi_libero_element(obs, "do it", rotate_180=True, resize_to=None)
    assert np.array_equal(element["observation/image"], obs["agentview_image"][::-1, ::-1])
    np.testing.assert_allclose(element["observation/state"], [1, 2, 3, 0, 0, 0, 0.04, -0.04])
    padded = openpi_libero_element(obs, "do it", rotate_180=False, resize_to=12)["observation/image"]
    assert padded.shape == (12, 12, 3) and not padded[:2].any()  # letterboxed: 4x6 -> 8x12 plus 2 rows each side


def test_as_policy_accepts_callables_and_objects() -> None:
    assert as_policy(lambda element: np.ones(7))({}).shape == (1, 7)
    assert as_policy(lambda element: {"actions": np.ones((3, 7))})({}).shape == (3, 7)
    assert as_policy(RecordingPolicy(4))({}).shape == (4, 7)


@pytest.mark.libero
def test_libero_suite_runs_the_same_loop(tmp_path: Path) -> None:
    pytest.importorskip("libero", reason="LIBERO is not installed: run in .venv-libero (make test-libero)")
    tasks = libero_tasks("libero_spatial", task_ids=[0], resolution=128, max_steps=5)
    assert len(tasks[0].initial_states) >= 1
    config = EvalConfig(out_dir=tmp_path, num_trials_per_task=1)
    policy = RecordingPolicy()
    summary = evaluate(tasks, policy, config, progress=False)
    assert summary["episodes"] == 1
    assert policy.requests and policy.requests[0]["observation/image"].shape == (224, 224, 3)
    frames = read_frames(
        json.loads(next((tmp_path / "libero_spatial").glob("*.json")).read_text())["episodes"][0]["video"]
    )
    assert frames[0].shape == (128, 2 * 128, 3)
