"""``aimbot regenerate --format lerobot-v30``: a drawable LeRobot dataset straight from the simulator, read back by
LeRobot's own ``LeRobotDataset`` and drawn on by the DrawCues transform as the numba core draws it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from .conftest import CAMERAS, HEIGHT, WIDTH

pytest.importorskip("pyarrow", reason="pyarrow is needed for LeRobot datasets (pip install aimbot[datasets])")

CHECK = Path(__file__).with_name("drawable_check.py")


@pytest.fixture(scope="module")
def drawable(recorded_demos: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from aimbot.datasets.regenerate import RegenerateConfig, regenerate_dataset, scratch_path_for

    out = tmp_path_factory.mktemp("drawable") / "lift"
    config = RegenerateConfig(CAMERAS, WIDTH, HEIGHT, "states")
    report = regenerate_dataset(recorded_demos, out, config, progress=False, limit=2, sink_format="lerobot-v30")
    assert len(report.written) == 2
    assert not scratch_path_for(out).exists()  # the HDF5 file it went through is gone
    return out


def test_the_drawable_dataset_holds_the_regenerated_frames_upright(drawable, regenerated):
    from aimbot.datasets.hdf5 import Hdf5Reader
    from aimbot.datasets.lerobot import LeRobotReader, with_feature_metadata
    from aimbot.datasets.spec import episode_inputs, load_spec, parse_spec

    info = with_feature_metadata(json.loads((drawable / "meta/info.json").read_text()))
    # LeRobot's names by default: its policies classify them and its editing tools take them (no '/')
    cameras = {f"observation.images.{name}{suffix}" for name in CAMERAS for suffix in ("", "_depth")}
    assert cameras | {"observation.state", "action", "camera.agentview.cam_from_world"} <= set(info["features"])
    assert not any("/" in name for name in info["features"])
    record = info["aimbot"]["drawable"]
    assert record["rgb_has_cues"] is False
    spec = parse_spec(record["spec"], source="info.json")
    assert {camera.orientation for camera in spec.cameras.values()} == {"none"}
    source, spec_path = regenerated  # the same demos regenerated to HDF5 with the same settings
    reader, out = Hdf5Reader(source), LeRobotReader(drawable)
    for position, index in enumerate(reader.episode_indices()[:2]):
        want_cameras, want_ee = episode_inputs(load_spec(spec_path), reader.read_episode(index), reader.metadata)
        got_cameras, got_ee = episode_inputs(spec, out.read_episode(position))
        for name, want in want_cameras.items():
            got = got_cameras[name]
            assert info["features"][spec.cameras[name].depth]["info"]["is_depth_map"] is True
            np.testing.assert_array_equal(got.depth, want.depth)  # float32 depth images: exact, upright
            np.testing.assert_array_equal(got.camera.cam_from_world, want.camera.cam_from_world)
            np.testing.assert_array_equal(got.camera.K, want.camera.K)
            assert np.abs(got.rgb.astype(int) - want.rgb).mean() < 4  # H.264
        np.testing.assert_array_equal(got_ee.position, want_ee.position)
        np.testing.assert_array_equal(got_ee.is_open, want_ee.is_open)


# Slow (about 110 s on 2 cores, 100 of them compiling the kernels afresh in LeRobot's environment): `make test-all`.
# In CI, tests/datasets/test_lerobot_own_reader.py loads the same drawable output with LeRobot's own reader and
# tests/torch/test_lerobot_example.py runs DrawCues as a LeRobot processor step there.
@pytest.mark.slow
def test_lerobot_reads_it_and_draw_cues_draws_the_core_pixels(drawable, tmp_path, run_in_lerobot):
    out = tmp_path / "check.json"
    run_in_lerobot([str(CHECK), str(drawable), str(out)])
    result = json.loads(out.read_text())
    assert result["lerobot_version"].startswith("0.4.") and result["frames"] > 40
    for name, camera in result["cameras"].items():
        assert camera["depth_shape"] == [1, HEIGHT, WIDTH], name  # LeRobot gives the depth in metres
        assert camera["frames_with_cue"] >= result["frames"] // 2, name
        assert camera["per_sample_max_levels"] <= 1.0, name  # the core's own weights, blended in float
        # The tensor engine: at float64 the core's pixels; at float32 a grazing surface now and then moves a
        # ray's stop a step or two (the wrist camera of one frame here), so a few pixels differ a lot.
        assert camera["batch_float64_max_levels"] <= 1.0, name
        assert camera["batch_share_over_1_level"] < 1e-3, name


def test_the_finger_qpos_rule_travels_into_the_drawable_dataset(recorded_demos: Path, tmp_path: Path):
    """``--open-rule finger_qpos`` with ``--format lerobot-v30``: the spec in info.json keeps the official
    LIBERO gripper rule and reads it from the dataset's own columns; here with ``layout="same"``, which keeps the
    regenerated file's names."""
    from aimbot.datasets.lerobot import LeRobotReader, with_feature_metadata
    from aimbot.datasets.regenerate import RegenerateConfig, regenerate_dataset
    from aimbot.datasets.spec import end_effector_poses, parse_spec, resolve

    out = tmp_path / "official"
    config = RegenerateConfig(CAMERAS, WIDTH, HEIGHT, "states", open_rule="finger_qpos")
    regenerate_dataset(recorded_demos, out, config, progress=False, limit=1, sink_format="lerobot-v30", layout="same")
    info = with_feature_metadata(json.loads((out / "meta/info.json").read_text()))
    assert {"obs/agentview_image", "obs/robot0_gripper_qpos", "actions"} <= set(info["features"])
    spec = parse_spec(info["aimbot"]["drawable"]["spec"])
    assert (spec.gripper.reduce, spec.gripper.open_when, spec.gripper.threshold) == ("min_abs", "above", 0.035)
    episode = LeRobotReader(out).read_episode(0)
    qpos = np.abs(resolve(spec.gripper.key, episode))
    is_open = end_effector_poses(spec, episode).is_open
    np.testing.assert_array_equal(is_open, (qpos > 0.035).all(axis=-1))
    assert is_open.any() and not is_open.all()
    # Resumed (or rerun) with LeRobot's names, the default: refused, it would mix two namings in one dataset.
    from aimbot.datasets.job import AugmentError

    with pytest.raises(AugmentError, match=r"drawable_layout 'same' then, 'lerobot' now"):
        regenerate_dataset(recorded_demos, out, config, progress=False, limit=1, sink_format="lerobot-v30")
    assert set(with_feature_metadata(json.loads((out / "meta/info.json").read_text()))["features"]) == set(
        info["features"]
    )
