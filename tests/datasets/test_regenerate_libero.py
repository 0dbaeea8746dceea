"""``aimbot regenerate`` on files in LIBERO's released layout, recorded here in a real LIBERO scene.

The fixture records two short demos of libero_spatial task 0 from its first benchmark initial state with
LIBERO's ``OffScreenRenderEnv`` and writes them as LIBERO's ``create_dataset.py`` does
(``libero_spatial/<task>_demo.hdf5``, 128x128 bottom-up images, the authors' BDDL path). Demo 1 starts with
the black bowl dropped onto the plate, so its replay succeeds (LIBERO's own success check); demo 0 does not.
LIBERO renders ~0.5 s per camera image with OSMesa, so everything here is a few frames.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.libero

h5py = pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")
pytest.importorskip("libero", reason="LIBERO is not installed: run in .venv-libero (make test-libero)")

from aimbot.datasets.episode import DatasetError  # noqa: E402
from aimbot.datasets.regenerate import RegenerateConfig, regenerate_dataset  # noqa: E402
from aimbot.sim import libero_data  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "sim"))
from simkit import cast_ray  # noqa: E402

SUITE, TASK_ID = "libero_spatial", 0
AUTHORS_ROOT = "/home/libero-authors/LIBERO/libero/libero/bddl_files"
MOVE = [0.4, 0.0, 0.2, 0.0, 0.0, 0.0, -1.0]
NOOP = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]
DEMO_ACTIONS = ([NOOP, NOOP, MOVE, MOVE, MOVE], [NOOP, MOVE, MOVE])
SIZE = 64
#: The states-mode test renders at OpenVLA's size: MuJoCo's 4x multisampling takes a pixel's depth from a
#: sample ~0.4 px off its centre, ~8 mm on the slanted table at 64x64, ~2 mm at 256x256 (OSMesa renders
#: LIBERO's scene in about the same time at either size).
DEPTH_SIZE = 256


@pytest.fixture(scope="module")
def scene():
    """libero_spatial task 0 (LIBERO's OffScreenRenderEnv, released 128x128 cameras) and its BDDL file."""
    from libero.libero import benchmark
    from libero.libero.envs import OffScreenRenderEnv

    from aimbot.sim.gl import fix_robosuite_render_contexts

    fix_robosuite_render_contexts()
    bddl = libero_data.bddl_path(SUITE, TASK_ID)
    # hard_reset=False: LIBERO's default rebuilds the model (seconds) on every reset
    env = OffScreenRenderEnv(bddl_file_name=str(bddl), camera_heights=128, camera_widths=128, hard_reset=False)
    env.seed(0)
    initial = benchmark.get_benchmark_dict()[SUITE]().get_task_init_states(TASK_ID)[0]
    yield env, bddl, initial
    env.close()


def bowl_on_plate(env, initial: np.ndarray) -> np.ndarray:
    """``initial`` with the black bowl 3 cm above the plate: it drops onto it (the task's goal) within the
    10 settle steps."""
    env.reset()
    obs = env.set_init_state(initial)
    sim = env.sim
    qpos = np.array(sim.data.get_joint_qpos("akita_black_bowl_1_joint0"))
    qpos[:3] = np.asarray(obs["plate_1_pos"]) + [0.0, 0.0, 0.03]
    sim.data.set_joint_qpos("akita_black_bowl_1_joint0", qpos)
    sim.forward()
    return np.asarray(sim.get_state().flatten())


@pytest.fixture(scope="module")
def released(scene, tmp_path_factory: pytest.TempPathFactory) -> Path:
    env, bddl, initial = scene
    starts = (initial, bowl_on_plate(env, initial))
    demos = [libero_data.record_demo(env, start, actions) for start, actions in zip(starts, DEMO_ACTIONS, strict=True)]
    path = tmp_path_factory.mktemp("released") / SUITE / f"{bddl.stem}_demo.hdf5"
    authors_path = f"{AUTHORS_ROOT}/{SUITE}/{bddl.name}"
    return libero_data.write_released_layout(path, demos, bddl, recorded_bddl_file_name=authors_path)


def test_fixture_has_the_released_layout(released: Path) -> None:
    with h5py.File(released) as f:
        data = f["data"]
        assert {"env_name", "problem_info", "macros_image_convention", "bddl_file_name", "bddl_file_content",
                "env_args", "num_demos", "total"} <= set(data.attrs)  # fmt: skip
        assert (
            data.attrs["bddl_file_name"].startswith(AUTHORS_ROOT) and data.attrs["macros_image_convention"] == "opengl"
        )
        assert "black bowl" in json.loads(data.attrs["problem_info"])["language_instruction"]
        demo = data["demo_0"]
        assert demo["obs/agentview_rgb"].shape == (5, 128, 128, 3)
        assert demo["robot_states"].shape == (5, 9) and demo["rewards"].dtype == np.uint8
        assert {"num_samples", "model_file", "init_state"} <= set(demo.attrs)


def test_states_mode_replays_exactly_and_depth_matches_mj_ray(released: Path, scene, tmp_path: Path, cli) -> None:
    """Through the command line, on the released file whose BDDL path is the authors': every frame, the
    source's states, the recorded end-effector, and metric depth equal to ``mj_ray`` through pixel centres."""
    import aimbot

    out = tmp_path / "regen.hdf5"
    done = cli.run("regenerate", str(released), str(out), "--size", str(DEPTH_SIZE), "--quiet")
    assert done.returncode == 0, done.stderr
    env, bddl, _ = scene
    with h5py.File(released) as src, h5py.File(out) as dst:
        assert json.loads(dst["data"].attrs["env_args"])["bddl_file"] == str(bddl)
        for name in ("demo_0", "demo_1"):
            s, d = src["data"][name], dst["data"][name]
            np.testing.assert_array_equal(d["states"][()], s["states"][()])
            np.testing.assert_array_equal(d["actions"][()], s["actions"][()])
            # robosuite's step reads the grip site before mj_step integrates the last substep; the replay reads
            # it from the state itself: the same pose to a fraction of a millimetre.
            np.testing.assert_allclose(d["obs/robot0_eef_pos"][()], s["obs/ee_pos"][()], atol=1e-3)
            np.testing.assert_array_equal(d["obs/robot0_eef_pos"][0], s["obs/ee_pos"][0])
            assert d["obs/agentview_depth"].shape == (len(s["actions"]), DEPTH_SIZE, DEPTH_SIZE)
        demo = dst["data/demo_0"]
        frame = 2
        state = demo["states"][frame]
        depth = demo["obs/agentview_depth"][frame][::-1]  # stored bottom-up -> top-down
        camera = aimbot.Camera(
            demo["obs/agentview_K"][frame], demo["obs/agentview_cam_from_world"][frame], DEPTH_SIZE, DEPTH_SIZE
        )
    env.sim.set_state_from_flattened(state)
    env.sim.forward()
    world_from_cam, K = camera.world_from_cam, camera.K
    errors = []
    for v in range(2, DEPTH_SIZE, 24):
        for u in range(2, DEPTH_SIZE, 24):
            direction = world_from_cam[:3, :3] @ np.array([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], 1.0])
            length = float(np.linalg.norm(direction))
            hit = cast_ray(env, world_from_cam[:3, 3], direction / length)
            if np.isfinite(hit.distance_m):
                errors.append(depth[v, u] - hit.distance_m / length)
    errors = np.abs(np.array(errors))
    assert len(errors) > 80
    # Multisampling (see DEPTH_SIZE) and silhouette pixels aside, depth agrees to millimetres.
    assert np.median(errors) < 0.003 and np.mean(errors < 0.01) >= 0.9, np.sort(errors)[-10:]


def test_actions_mode_follows_openvla(released: Path, tmp_path: Path) -> None:
    """OpenVLA's protocol on LIBERO: 10 settle steps, no-ops dropped, only the successful replay kept."""
    out = tmp_path / "actions.hdf5"
    report = regenerate_dataset(released, out, RegenerateConfig(("agentview",), SIZE, SIZE, "actions"), progress=False)
    assert report.written == (1,) and report.failed_replays == (0,)
    assert report.noops_dropped == 2 + 1
    with h5py.File(out) as f:
        assert sorted(f["data"]) == ["demo_1"]
        demo = f["data/demo_1"]
        np.testing.assert_array_equal(demo["actions"][()], np.array(DEMO_ACTIONS[1][1:]))
        assert demo["obs/agentview_image"].shape == (2, SIZE, SIZE, 3)
        assert demo["rewards"].dtype == np.uint8 and list(demo["dones"][()]) == [0, 1]
        meta = json.loads(f["data"].attrs["aimbot_regenerate"])
        assert meta["wait_steps"] == 10 and meta["dropped_failed_replays"] == [0]


def test_task_is_found_by_bddl_path_file_name_or_content(released: Path, tmp_path: Path) -> None:
    from aimbot.datasets.hdf5 import Hdf5Reader

    metadata = Hdf5Reader(released).metadata
    bddl = libero_data.bddl_path(SUITE, TASK_ID)
    assert libero_data.resolve_bddl(metadata, released) == bddl  # the part after bddl_files/
    elsewhere = {**metadata, "bddl_file_name": "/nowhere/x.bddl",
                 "env_args": {**metadata["env_args"], "bddl_file": "/nowhere/x.bddl"}}  # fmt: skip
    assert libero_data.resolve_bddl(elsewhere, released) == bddl  # the file name <task>_demo.hdf5
    renamed = tmp_path / "renamed.hdf5"
    from_content = libero_data.resolve_bddl(elsewhere, renamed)  # bddl_file_content
    assert from_content.read_text() == bddl.read_text()
    nothing = {k: v for k, v in elsewhere.items() if k != "bddl_file_content"}
    with pytest.raises(DatasetError) as error:
        libero_data.resolve_bddl(nothing, renamed)
    message = str(error.value)
    for tried in ("/nowhere/x.bddl", "renamed.hdf5", "bddl_file_content"):
        assert tried in message
    copy = tmp_path / "copy.hdf5"
    shutil.copy(released, copy)
    with h5py.File(copy, "r+") as f:
        f["data"].attrs["env_args"] = json.dumps(elsewhere["env_args"])
        f["data"].attrs["bddl_file_name"] = "/nowhere/x.bddl"
        del f["data"].attrs["bddl_file_content"]
    with pytest.raises(DatasetError, match="cannot find the LIBERO task"):
        regenerate_dataset(copy, tmp_path / "o.hdf5", RegenerateConfig(("agentview",), 16, 16), progress=False)
