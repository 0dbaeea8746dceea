"""``aimbot inspect``: feature listing and spec checking from the command line."""

import numpy as np
import pytest

pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")
pytest.importorskip("pyarrow", reason="pyarrow is needed for LeRobot datasets (pip install aimbot[datasets])")

from aimbot.cli import main  # noqa: E402
from aimbot.datasets.episode import DatasetError, Episode  # noqa: E402
from aimbot.datasets.hdf5 import Hdf5Writer  # noqa: E402
from aimbot.datasets.inspect import open_dataset  # noqa: E402
from aimbot.datasets.lerobot import LeRobotFormat, LeRobotWriter  # noqa: E402

H, W = 16, 24

SPEC = """
[cameras.agentview]
rgb = "obs/agentview_image"
depth = "obs/agentview_depth"
K = [[20.0, 0.0, 11.5], [0.0, 20.0, 7.5], [0.0, 0.0, 1.0]]
cam_from_world = "obs/agentview_cam_from_world"

[end_effector]
position = "obs/robot0_eef_pos"
rotation = "obs/robot0_eef_quat"
rotation_convention = "quat_xyzw"

[gripper]
key = "obs/robot0_gripper_qpos"
reduce = "difference"
threshold = 0.02
"""


def episode(i, n):
    return Episode(
        i,
        {
            "actions": np.zeros((n, 7)),
            "obs/agentview_image": np.zeros((n, H, W, 3), np.uint8),
            "obs/agentview_depth": np.ones((n, H, W), np.float32),
            "obs/agentview_cam_from_world": np.broadcast_to(np.eye(4), (n, 4, 4)).copy(),
            "obs/robot0_eef_pos": np.zeros((n, 3)),
            "obs/robot0_eef_quat": np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
            "obs/robot0_gripper_qpos": np.zeros((n, 2)),
        },
    )


def run(argv):
    """``aimbot ARGV`` through the command's own entry point (its error handling included)."""
    return main(argv)


@pytest.fixture
def hdf5_dataset(tmp_path):
    path = tmp_path / "demo.hdf5"
    w = Hdf5Writer(path, data_attrs={"env_args": {"env_kwargs": {"control_freq": 20}}})
    w.write_episode(episode(0, 4))
    w.write_episode(episode(1, 6))
    w.finalize({})
    return path


def test_inspect_hdf5_lists_features_and_checks_spec(hdf5_dataset, tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC)
    assert run(["inspect", str(hdf5_dataset), "--spec", str(spec)]) == 0
    out = capsys.readouterr().out
    assert "episodes: 2" in out and "frames:   10" in out and "fps:      20" in out
    assert "obs/agentview_image" in out and "image" in out and "(16, 24, 3)" in out
    assert "obs/agentview_depth" in out and "depth" in out
    assert "OK" in out


def test_inspect_reports_spec_problems(hdf5_dataset, tmp_path, capsys):
    spec = tmp_path / "spec.toml"
    spec.write_text(SPEC.replace("obs/agentview_depth", "obs/agentview_dpth").replace('quat"', 'quat[0:3]"'))
    assert run(["inspect", str(hdf5_dataset), "--spec", str(spec)]) == 2
    out, err = capsys.readouterr()
    assert err.startswith("aimbot inspect: error: --spec: ") and "(2 problems, listed above;" in err
    assert len(err.splitlines()) == 1
    assert "cameras.agentview.depth: key 'obs/agentview_dpth' not found" in out
    assert "end_effector.rotation: 'obs/robot0_eef_quat[0:3]' has per-frame shape (3,), expected (4,)" in out


def test_inspect_lerobot_and_bad_paths(tmp_path, capsys):
    root = tmp_path / "lerobot"
    w = LeRobotWriter(root, LeRobotFormat(version="v3.0"))
    w.write_episode(
        Episode(0, {"image": np.zeros((3, H, W, 3), np.uint8), "state": np.zeros((3, 8), np.float32)}, task="t")
    )
    w.finalize({})
    assert run(["inspect", str(root)]) == 0
    out = capsys.readouterr().out
    assert "lerobot-v3.0" in out and "video" in out and "h264/yuv420p" in out and "frames:   3" in out
    assert run(["inspect", str(tmp_path / "missing")]) == 2
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "x.txt").write_text("x")
    with pytest.raises(DatasetError, match="unknown dataset file type"):
        open_dataset(tmp_path / "x.txt")
