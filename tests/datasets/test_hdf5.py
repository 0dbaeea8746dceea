"""robomimic / LIBERO HDF5 reader and writer, checked with h5py directly."""

import json

import numpy as np
import pytest

h5py = pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")

from aimbot.datasets.engines import run_tasks  # noqa: E402
from aimbot.datasets.episode import DatasetError, Episode  # noqa: E402
from aimbot.datasets.hdf5 import Hdf5Reader, Hdf5Writer, to_libero_layout  # noqa: E402

H, W = 16, 24
ENV_ARGS = {"env_name": "Lift", "type": 1, "env_kwargs": {"control_freq": 20, "camera_names": ["agentview"]}}


def make_episode(index, n):
    rng = np.random.default_rng(index)
    quat = rng.normal(size=(n, 4))
    return Episode(
        index=index,
        columns={
            "actions": rng.normal(size=(n, 7)),
            "states": rng.normal(size=(n, 32)),
            "rewards": np.zeros(n),
            "dones": np.r_[np.zeros(n - 1), 1].astype(np.int64),
            "obs/agentview_image": rng.integers(0, 255, (n, H, W, 3), dtype=np.uint8),
            "obs/agentview_image_raw": rng.integers(0, 255, (n, H, W, 3), dtype=np.uint8),
            "obs/agentview_depth": rng.uniform(0.1, 2, (n, H, W)).astype(np.float32),
            "obs/agentview_cam_from_world": np.broadcast_to(np.eye(4), (n, 4, 4)).copy(),
            "obs/robot0_eye_in_hand_image": rng.integers(0, 255, (n, H, W, 3), dtype=np.uint8),
            "obs/robot0_eef_pos": rng.normal(size=(n, 3)),
            "obs/robot0_eef_quat": quat / np.linalg.norm(quat, axis=1, keepdims=True),
            "obs/robot0_gripper_qpos": rng.normal(size=(n, 2)),
            "obs/robot0_joint_pos": rng.normal(size=(n, 7)),
        },
        attrs={"model_file": "<mujoco/>", "init_state": rng.normal(size=32)},
    )


def write_raw_libero(path, lengths, *, drop=None, short=None):
    """A LIBERO-style file written with h5py alone (independent of the writer)."""
    with h5py.File(path, "w") as f:
        data = f.create_group("data")
        data.attrs["env_args"] = json.dumps(ENV_ARGS)
        data.attrs["problem_info"] = json.dumps({"language_instruction": "put the bowl on the plate"})
        data.attrs["bddl_file_name"] = "x.bddl"
        for i, n in enumerate(lengths):
            g = data.create_group(f"demo_{i}")
            g.attrs["num_samples"] = n
            g.attrs["model_file"] = "<mujoco/>"
            g.create_dataset("actions", data=np.full((n, 7), i, np.float64))
            g.create_dataset("obs/agentview_rgb", data=np.full((n, H, W, 3), i, np.uint8))
            if drop != (i, "obs/ee_pos"):
                g.create_dataset("obs/ee_pos", data=np.zeros((n, 3)))
            m = n - 1 if short == (i, "obs/gripper_states") else n
            g.create_dataset("obs/gripper_states", data=np.zeros((m, 2)))


def test_reader_on_raw_libero_file(tmp_path):
    path = tmp_path / "libero.hdf5"
    write_raw_libero(path, [4, 6])
    r = Hdf5Reader(path)
    assert r.episode_indices() == [0, 1]
    feats = r.features()
    assert feats["obs/agentview_rgb"].kind == "image" and feats["obs/agentview_rgb"].shape == (H, W, 3)
    assert feats["actions"].kind == "numeric" and feats["actions"].shape == (7,)
    meta = r.metadata
    assert meta["env_args"] == ENV_ARGS and meta["fps"] == 20 and meta["tasks"] == ["put the bowl on the plate"]
    assert meta["bddl_file_name"] == "x.bddl"
    ep = r.read_episode(1)
    assert ep.length == 6 and ep.task == "put the bowl on the plate"
    assert ep.attrs["model_file"] == "<mujoco/>"
    assert np.all(ep.columns["obs/agentview_rgb"] == 1)
    assert r.episode_length(0) == 4


def test_missing_key_names_episode_and_key(tmp_path):
    path = tmp_path / "bad.hdf5"
    write_raw_libero(path, [3, 3, 3], drop=(2, "obs/ee_pos"))
    r = Hdf5Reader(path)
    r.read_episode(1)
    with pytest.raises(DatasetError, match=r"episode 2, key 'obs/ee_pos': missing"):
        r.read_episode(2)


def test_mismatched_lengths_name_episode_and_key(tmp_path):
    path = tmp_path / "bad.hdf5"
    write_raw_libero(path, [5, 5], short=(1, "obs/gripper_states"))
    with pytest.raises(DatasetError, match=r"episode 1, key 'obs/gripper_states': has 4 frames"):
        Hdf5Reader(path).read_episode(1)


def test_truncated_episode_against_num_samples(tmp_path):
    path = tmp_path / "bad.hdf5"
    write_raw_libero(path, [5])
    with h5py.File(path, "a") as f:
        f["data/demo_0"].attrs["num_samples"] = 9
    with pytest.raises(DatasetError, match=r"episode 0, key 'actions'.*num_samples says 9"):
        Hdf5Reader(path).read_episode(0)


def test_truncated_file_is_a_dataset_error(tmp_path):
    path = tmp_path / "cut.hdf5"
    write_raw_libero(path, [50, 50])
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(DatasetError):
        r = Hdf5Reader(path)
        for i in r.episode_indices():
            r.read_episode(i)


def _write_in_process(args):
    path, index, n = args
    Hdf5Writer(path).write_episode(make_episode(index, n))


def test_writer_parallel_processes_then_finalize(tmp_path):
    out = tmp_path / "out.hdf5"
    # Through the job's own worker pool (spawned processes): a fork-based pool here hung the suite
    # once PyAV's threads had run in this process (issue 9).
    outcomes = list(run_tasks(_write_in_process, [(out, 0, 4), (out, 1, 3), (out, 2, 5)], workers=2))
    assert [o.error for o in outcomes] == [None, None, None]
    w = Hdf5Writer(out, data_attrs={"env_args": ENV_ARGS})
    assert w.finished_episodes() == {0, 1, 2}
    assert not out.exists()
    w.finalize({"aimbot": {"style": "default", "version": "0.1.0"}})
    assert not w.parts.exists()
    with h5py.File(out, "r") as f:
        data = f["data"]
        assert sorted(data) == ["demo_0", "demo_1", "demo_2"]
        assert json.loads(data.attrs["env_args"]) == ENV_ARGS
        assert json.loads(data.attrs["aimbot"])["style"] == "default"
        assert data.attrs["total"] == 12
        for i, n in [(0, 4), (1, 3), (2, 5)]:
            src = make_episode(i, n)
            g = data[f"demo_{i}"]
            assert g.attrs["num_samples"] == n and g.attrs["model_file"] == "<mujoco/>"
            np.testing.assert_array_equal(g.attrs["init_state"], src.attrs["init_state"])
            for key, value in src.columns.items():
                np.testing.assert_array_equal(g[key][()], value)
    # Our reader agrees, including the metadata.
    r = Hdf5Reader(out)
    assert r.metadata["aimbot"]["version"] == "0.1.0"
    assert r.features()["obs/agentview_depth"].kind == "depth"


def test_resume_after_finalize_adds_episodes_and_ignores_temp_files(tmp_path):
    out = tmp_path / "out.hdf5"
    w = Hdf5Writer(out)
    w.write_episode(make_episode(0, 3))
    w.finalize({})
    assert w.finished_episodes() == {0}
    # a killed worker leaves a temporary file: it is not a finished episode
    w.parts.mkdir()
    (w.parts / ".demo_1.abcd1234.tmp.hdf5").write_bytes(b"half")
    assert w.finished_episodes() == {0}
    w.write_episode(make_episode(1, 2))
    w.finalize({})
    with h5py.File(out, "r") as f:
        assert sorted(f["data"]) == ["demo_0", "demo_1"]
        assert f["data"].attrs["total"] == 5


def test_libero_layout_matches_openvla_keys(tmp_path):
    out = tmp_path / "libero.hdf5"
    src = make_episode(0, 4)
    w = Hdf5Writer(out, layout="libero")
    w.write_episode(src)
    w.finalize({})
    with h5py.File(out, "r") as f:
        obs = f["data/demo_0/obs"]
        for key in (
            "agentview_rgb",
            "agentview_rgb_raw",
            "eye_in_hand_rgb",
            "ee_states",
            "ee_pos",
            "ee_ori",
            "gripper_states",
            "joint_states",
        ):
            assert key in obs, key
        np.testing.assert_array_equal(obs["agentview_rgb"][()], src.columns["obs/agentview_image"])
        np.testing.assert_array_equal(obs["ee_pos"][()], src.columns["obs/robot0_eef_pos"])
        assert obs["ee_states"].shape == (4, 6)
        for key in ("actions", "dones", "rewards", "states"):
            assert key in f["data/demo_0"]


def test_libero_axis_angle_matches_rotation():
    import aimbot

    ep = make_episode(3, 5)
    lib = to_libero_layout(ep).columns
    rot_from_aa = aimbot.axis_angle_to_matrix(lib["obs/ee_ori"])
    rot_from_q = aimbot.quat_to_matrix(ep.columns["obs/robot0_eef_quat"], order="xyzw")
    np.testing.assert_allclose(rot_from_aa, rot_from_q, atol=1e-9)
