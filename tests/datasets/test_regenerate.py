"""Regeneration of recorded robosuite demos with RGB, metric depth and per-frame cameras."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from aimbot.datasets.episode import DatasetError
from aimbot.datasets.regenerate import (
    RegenerateConfig,
    env_spec_from_metadata,
    is_noop,
    regenerate_dataset,
    spec_path_for,
)
from aimbot.errors import InputError

h5py = pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")

from .conftest import CAMERAS, EPISODES, HEIGHT, STEPS, WIDTH  # noqa: E402


def test_recorded_demos_have_robosuite_and_robomimic_metadata(recorded_demos: Path) -> None:
    with h5py.File(recorded_demos) as f:
        data = f["data"]
        assert sorted(data) == [f"demo_{i}" for i in range(1, EPISODES + 1)]
        env_args = json.loads(data.attrs["env_args"])
        assert env_args["env_name"] == "Lift" and env_args["type"] == 1
        assert json.loads(data.attrs["env_info"])["robots"] == "Panda"
        for name in data:
            demo = data[name]
            assert demo["states"].shape[0] == demo["actions"].shape[0] == STEPS
            assert demo.attrs["num_samples"] == STEPS and "<mujoco" in demo.attrs["model_file"]


def test_states_mode_keeps_every_frame_and_copies_states_and_actions(recorded_demos: Path, regenerated) -> None:
    out, spec = regenerated
    assert spec.is_file() and "[cameras.agentview]" in spec.read_text()
    with h5py.File(recorded_demos) as src, h5py.File(out) as dst:
        assert sorted(dst["data"]) == sorted(src["data"])
        meta = json.loads(dst["data"].attrs["aimbot_regenerate"])
        assert meta["mode"] == "states" and meta["cameras"] == list(CAMERAS)
        assert (meta["width"], meta["height"]) == (WIDTH, HEIGHT)
        for name in src["data"]:
            s, d = src["data"][name], dst["data"][name]
            np.testing.assert_array_equal(d["states"][()], s["states"][()])
            np.testing.assert_array_equal(d["actions"][()], s["actions"][()])
            assert d.attrs["model_file"] == s.attrs["model_file"]
            for cam in CAMERAS:
                assert d[f"obs/{cam}_image"].shape == (STEPS, HEIGHT, WIDTH, 3)
                assert d[f"obs/{cam}_depth"].shape == (STEPS, HEIGHT, WIDTH)
                assert d[f"obs/{cam}_depth"].dtype == np.float32
                assert d[f"obs/{cam}_K"].shape == (STEPS, 3, 3)
                assert d[f"obs/{cam}_cam_from_world"].shape == (STEPS, 4, 4)
            wrist = d["obs/robot0_eye_in_hand_cam_from_world"][()]
            assert np.abs(wrist[0] - wrist[-1]).max() > 0.01  # the wrist camera moves with the arm
            fixed = d["obs/agentview_cam_from_world"][()]
            np.testing.assert_allclose(fixed, np.broadcast_to(fixed[0], fixed.shape))


def test_depth_and_cameras_locate_the_cube(regenerated) -> None:
    """Project the cube centre with the stored camera: the upright image shows red there and the
    metric depth there is the cube's visible surface: nearer than the centre by less than its half
    diagonal (the cube's half size is ~2 cm, seen from above at an angle)."""
    import aimbot

    out, _ = regenerated
    with h5py.File(out) as f:
        demo = f["data/demo_1"]
        cube = demo["obs/cube_pos"][0]
        rgb = demo["obs/agentview_image"][0][::-1]  # stored bottom-up -> upright
        depth = demo["obs/agentview_depth"][0][::-1]
        camera = aimbot.Camera(demo["obs/agentview_K"][0], demo["obs/agentview_cam_from_world"][0], WIDTH, HEIGHT)
    uv, z = camera.project(cube[None])
    u, v = int(round(uv[0, 0])), int(round(uv[0, 1]))
    assert 0 <= u < WIDTH and 0 <= v < HEIGHT
    r, g, b = (int(c) for c in rgb[v, u])
    assert r > 100 and r > 2 * g and r > 2 * b, f"pixel {(u, v)} is {(r, g, b)}, not the red cube"
    assert 0.005 < z[0] - depth[v, u] < 0.04


def test_actions_mode_drops_noops_and_failed_replays(recorded_demos: Path, tmp_path: Path) -> None:
    src = tmp_path / "demo.hdf5"
    shutil.copy(recorded_demos, src)
    with h5py.File(src, "r+") as f:
        d1 = f["data/demo_1"]
        actions = d1["actions"][()]
        noop = np.zeros_like(actions[:2])
        noop[:, -1] = actions[0, -1]  # same gripper command as the first kept action: a no-op
        del d1["actions"]
        d1["actions"] = np.concatenate([noop, actions])
        states = d1["states"][()]
        del d1["states"]
        d1["states"] = np.concatenate([states[:2], states])  # lengths match; the first state is unchanged
        del d1.attrs["num_samples"]
        d2 = f["data/demo_2"]
        still = np.zeros_like(d2["actions"][()])
        still[:, -1] = -1.0  # never closes the gripper: the cube is not lifted
        del d2["actions"]
        d2["actions"] = still
        del f["data/demo_3"]
    out = tmp_path / "replayed.hdf5"
    report = regenerate_dataset(src, out, RegenerateConfig(("agentview",), 32, 24, "actions"), progress=False)
    assert report.written == (1,) and report.failed_replays == (2,)
    assert report.noops_dropped == 2 + STEPS  # the two inserted ones and every step of demo 2
    with h5py.File(out) as f:
        assert sorted(f["data"]) == ["demo_1"]
        demo = f["data/demo_1"]
        np.testing.assert_array_equal(demo["actions"][()], actions)  # the no-ops are gone
        assert demo["obs/agentview_image"].shape[0] == STEPS
        assert demo["dones"][-1] == 1 and demo["rewards"][()].sum() == 1
        meta = json.loads(f["data"].attrs["aimbot_regenerate"])
        assert meta["dropped_failed_replays"] == [2] and meta["wait_steps"] == 10


def test_is_noop_follows_openvla() -> None:
    assert is_noop(np.array([0, 0, 0, 0, 0, 0, -1.0]), None)
    assert not is_noop(np.array([0.1, 0, 0, 0, 0, 0, -1.0]), None)
    assert is_noop(np.array([0, 0, 0, 0, 0, 0, 1.0]), np.array([0.3, 0, 0, 0, 0, 0, 1.0]))
    assert not is_noop(np.array([0, 0, 0, 0, 0, 0, 1.0]), np.array([0.3, 0, 0, 0, 0, 0, -1.0]))  # gripper closes


def test_cli_regenerates_with_limit_and_resumes(recorded_demos: Path, tmp_path: Path, cli) -> None:
    out = tmp_path / "cli.hdf5"
    source = tmp_path / "demos.hdf5"
    shutil.copy(recorded_demos, source)
    with h5py.File(source, "r+") as f:
        f["data"].attrs["num_demos"] = len(f["data"])  # as LIBERO's files count their demos
    done = cli.run("regenerate", str(source), str(out), "--cameras", "agentview", "--size", "40x32",
                   "--limit", "1", "--quiet", "--open-rule", "finger_qpos")  # fmt: skip
    assert done.returncode == 0, done.stderr
    spec = spec_path_for(out).read_text()
    assert 'key = "obs/robot0_gripper_qpos"\nreduce = "min_abs"\nopen_when = "above"\nthreshold = 0.035' in spec
    assert "robosuite" not in done.stderr and "WARNING" not in done.stderr  # --quiet silences the simulator
    with h5py.File(out) as f:
        assert sorted(f["data"]) == ["demo_1"]
        assert f["data/demo_1/obs/agentview_image"].shape == (STEPS, 32, 40, 3)
        assert "obs/robot0_eye_in_hand_image" not in f["data/demo_1"]
        assert f["data"].attrs["num_demos"] == 1  # the demos this file holds, not the source's 3
    report = regenerate_dataset(source, out, RegenerateConfig(("agentview",), 40, 32), limit=2, progress=False)
    assert report.skipped == (1,) and report.written == (2,)
    with h5py.File(out) as f:
        assert sorted(f["data"]) == ["demo_1", "demo_2"] and f["data"].attrs["num_demos"] == 2


def test_errors_name_the_key(recorded_demos: Path, tmp_path: Path) -> None:
    with pytest.raises(DatasetError, match="env_args"):
        env_spec_from_metadata({"date": "today"}, "x.hdf5")
    src = tmp_path / "nostates.hdf5"
    shutil.copy(recorded_demos, src)
    with h5py.File(src, "r+") as f:
        for name in list(f["data"]):
            del f[f"data/{name}/states"]
    with pytest.raises(DatasetError, match=r"demo 1.*'states'"):
        regenerate_dataset(src, tmp_path / "out.hdf5", RegenerateConfig(("agentview",), 16, 16), progress=False)
    with pytest.raises(DatasetError, match="no camera .nosuchcam."):
        regenerate_dataset(
            recorded_demos, tmp_path / "o.hdf5", RegenerateConfig(("nosuchcam",), 16, 16), progress=False
        )


@pytest.mark.parametrize(
    ("extra", "destination", "argument", "problem"),
    [
        ([], "out", "destination", "no .hdf5 suffix"),
        ([], "recorded", "destination", "is the source dataset"),
        (["--workers", "0"], "out.hdf5", "workers", "integer >= 1, got 0"),
        (["--limit", "-1"], "out.hdf5", "limit", "integer >= 1, got -1"),
        (["--ray-address", "auto"], "out.hdf5", "ray_address", "engine is 'local'"),
        (["--size", "big"], "out.hdf5", "--size", "'big'"),
        (["--layout", "lerobot"], "out.hdf5", "layout", "is for LeRobot formats"),
    ],
)
def test_regenerate_checks_every_argument_before_any_work(
    recorded_demos: Path, tmp_path: Path, capsys, extra, destination, argument, problem
) -> None:
    from aimbot.cli import main

    source = tmp_path / "recorded.hdf5"
    shutil.copy(recorded_demos, source)
    out = source if destination == "recorded" else tmp_path / destination
    before = {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")}
    try:
        code = main(["regenerate", str(source), str(out), "--cameras", "agentview", "--size", "16", "--quiet", *extra])
    except SystemExit as usage_error:  # argparse's own check of a flag's value (--size)
        code = usage_error.code
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith(f"aimbot regenerate: error: {argument}: ") and problem in err and "; " in err, err
    assert {p: p.stat().st_mtime_ns for p in tmp_path.rglob("*")} == before  # nothing written or touched


def test_the_finger_qpos_spec_reads_the_official_libero_open_rule(regenerated, tmp_path: Path) -> None:
    """``open_rule="finger_qpos"``: the spec's gripper is open exactly where both finger joints have
    ``|qpos| > 0.035`` (aimbot_libero_open_rule), on the frames of a real regenerated file."""
    from aimbot.datasets.inspect import open_dataset
    from aimbot.datasets.regenerate import regenerated_spec
    from aimbot.datasets.spec import end_effector_poses, load_spec
    from aimbot.sim.obs import aimbot_libero_open_rule

    out, action_spec = regenerated
    official = tmp_path / "official.aimbot.toml"
    official.write_text(regenerated_spec(RegenerateConfig(CAMERAS, WIDTH, HEIGHT, open_rule="finger_qpos")))
    reader = open_dataset(out)
    episode = reader.read_episode(reader.episode_indices()[0])
    is_open = end_effector_poses(load_spec(official), episode, reader.metadata).is_open
    with h5py.File(out) as f:
        qpos = f["data/demo_1/obs/robot0_gripper_qpos"][()]
    np.testing.assert_array_equal(is_open, aimbot_libero_open_rule({"robot0_gripper_qpos": qpos}))
    assert is_open.any() and not is_open.all()  # the scripted demo opens, then closes on the cube
    by_action = end_effector_poses(load_spec(action_spec), episode, reader.metadata).is_open
    assert not np.array_equal(is_open, by_action)  # the rules disagree while the fingers move
    with pytest.raises(InputError, match="open_rule: is 'width'"):
        RegenerateConfig(CAMERAS, open_rule="width")


@pytest.mark.parametrize(
    ("failure", "expected"),
    [
        (OSError(27, "File too large", "/data/out.hdf5"), "/data/out.hdf5: File too large; check the path"),
        (RuntimeError("mujoco exploded"), "RuntimeError('mujoco exploded') (set AIMBOT_TRACEBACK=1"),
    ],
)
def test_a_failed_demo_is_one_error_line_without_a_traceback(recorded_demos, tmp_path, monkeypatch, capsys,
                                                             failure, expected):  # fmt: skip
    """A write refused in a task (EFBIG, a full disk) reads like any other refused write; a bug's traceback is
    kept for ``AIMBOT_TRACEBACK=1`` instead of being flattened into the error line."""
    import aimbot.datasets.regenerate as regenerate
    from aimbot.cli import main

    def fail(task):
        raise failure

    monkeypatch.setattr(regenerate, "regenerate_episode", fail)
    monkeypatch.delenv("AIMBOT_TRACEBACK", raising=False)
    argv = ["regenerate", str(recorded_demos), str(tmp_path / "out.hdf5"), "--size", "16", "--quiet"]
    assert main(argv) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("aimbot regenerate: error: ") and expected in lines[0], lines
    assert "Traceback" not in lines[0]
    monkeypatch.setenv("AIMBOT_TRACEBACK", "1")
    assert main(argv) == 2
    shown = capsys.readouterr().err
    assert ("Traceback (most recent call last)" in shown) == isinstance(failure, RuntimeError), shown
