"""``aimbot inspect DATASET --write-spec``: a spec template from a dataset's features, TODOs refused until
filled; ``aimbot augment`` without ``--spec`` uses the spec a dataset carries."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from aimbot.cli import main as aimbot_main

h5py = pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")
pytest.importorskip("pyarrow", reason="pyarrow is needed for LeRobot datasets (pip install aimbot[datasets])")

from aimbot.datasets.episode import Episode  # noqa: E402
from aimbot.datasets.hdf5 import Hdf5Reader  # noqa: E402
from aimbot.datasets.inspect import open_dataset  # noqa: E402
from aimbot.datasets.lerobot import LeRobotFormat, LeRobotReader, LeRobotWriter  # noqa: E402
from aimbot.datasets.spec import SpecError, check_spec, episode_inputs, load_spec  # noqa: E402


def write_template(dataset: Path, out: Path, capsys) -> tuple[str, int]:
    assert aimbot_main(["inspect", str(dataset), "--write-spec", str(out)]) == 0, capsys.readouterr().err
    line = capsys.readouterr().out
    todos = re.search(r"(\d+) value\(s\) to fill in", line)
    return out.read_text(), int(todos[1]) if todos else 0


def test_a_regenerated_file_gets_a_complete_template_that_means_its_own_spec(regenerated, tmp_path, capsys):
    """robomimic layout + regenerate's depth, K, poses and recorded image layout: nothing left to fill in,
    and the template gives the inputs of the spec regenerate wrote."""
    source, spec_path = regenerated
    text, todos = write_template(source, tmp_path / "template.toml", capsys)
    assert todos == 0 and '= "TODO' not in text
    assert 'kind = "wrist"' in text and 'orientation = "flip_vertical"' in text
    template, official = load_spec(tmp_path / "template.toml"), load_spec(spec_path)
    reader = Hdf5Reader(source)
    assert check_spec(template, reader.features(), reader.metadata) == []
    episode = reader.read_episode(reader.episode_indices()[0])
    (got, got_ee), (want, want_ee) = episode_inputs(template, episode), episode_inputs(official, episode)
    assert set(got) == set(want)
    for name, camera in want.items():
        assert (got[name].kind, got[name].orientation, got[name].depth_scale) == (camera.kind, camera.orientation, None)
        np.testing.assert_array_equal(got[name].camera.cam_from_world, camera.camera.cam_from_world)
    np.testing.assert_array_equal(got_ee.world_from_ee, want_ee.world_from_ee)
    np.testing.assert_array_equal(got_ee.is_open, want_ee.is_open)
    capsys.readouterr()
    assert aimbot_main(["inspect", str(source), "--write-spec", str(tmp_path / "template.toml")]) == 2
    err = capsys.readouterr().err
    assert "--write-spec: " in err and "already exists" in err


def test_a_drawable_lerobot_output_templates_its_unaugmented_images(augmented_v30, tmp_path, capsys):
    text, todos = write_template(augmented_v30, tmp_path / "v30.toml", capsys)
    assert todos == 0, text
    assert 'rgb = "obs/agentview_image_raw"' in text  # not the column that carries the cues
    reader = LeRobotReader(augmented_v30)
    assert check_spec(load_spec(tmp_path / "v30.toml"), reader.features(), reader.metadata) == []


def test_what_the_features_cannot_tell_is_a_todo_that_inspect_refuses(tmp_path, capsys):
    """A LeRobot dataset with RGB, integer depth and a state vector only: the unit, layout, K, pose, rotation
    order and gripper rule are TODOs, and the template is refused until they are filled in."""
    root = tmp_path / "plain"
    writer = LeRobotWriter(root, LeRobotFormat(version="v2.1", images="image", depth="image"))
    frames = 3
    writer.write_episode(Episode(0, {
        "observation.images.front": np.zeros((frames, 16, 16, 3), np.uint8),
        "observation.images.front_depth": np.ones((frames, 16, 16), np.float32),
        "observation.images.wrist": np.zeros((frames, 16, 16, 3), np.uint8),
        "observation.state": np.zeros((frames, 8), np.float32), "action": np.zeros((frames, 7), np.float32),
    }, task="pick"))  # fmt: skip
    writer.finalize({})
    text, todos = write_template(root, tmp_path / "plain.toml", capsys)
    assert 'rgb = "observation.images.front"' in text and 'depth = "observation.images.front_depth"' in text
    assert "[cameras.wrist]" in text and 'kind = "wrist"' in text
    assert todos == text.count('= "TODO: ') >= 8
    with pytest.raises(SpecError, match=r"plain.toml: cameras.front.orientation: is still the template's 'TODO: "):
        load_spec(tmp_path / "plain.toml")
    capsys.readouterr()
    assert aimbot_main(["inspect", str(root), "--spec", str(tmp_path / "plain.toml")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("aimbot inspect: error: ") and "is still the template's 'TODO: " in err
    filled = text
    for todo in re.findall(r'(?<== )"TODO: [^"]*"', text):
        filled = filled.replace(todo, '"none"' if "flip_vertical" in todo else '"x"', 1)
    (tmp_path / "filled.toml").write_text(filled)
    with pytest.raises(SpecError, match=r"filled.toml: end_effector.rotation_convention: 'x' is not one of"):
        # filled in (with nonsense): no TODO left, an ordinary spec check now
        load_spec(tmp_path / "filled.toml")
    assert open_dataset(root).features()["observation.state"].shape == (8,)


def test_augment_without_spec_uses_the_spec_the_dataset_carries(augmented_v30, regenerated, tmp_path, capsys):
    out = tmp_path / "again.hdf5"
    assert aimbot_main(["augment", str(augmented_v30), str(out), "--format", "hdf5", "--style", "bullseye",
                        "--limit", "1", "--quiet"]) == 0, capsys.readouterr().err  # fmt: skip
    assert "wrote 1 episodes" in capsys.readouterr().out
    with h5py.File(out) as f:
        import json

        assert json.loads(f["data"].attrs["aimbot"])["spec"] == 'aimbot["drawable"]["spec"] (the dataset\'s own)'
    bare = tmp_path / "bare.hdf5"
    source, _ = regenerated
    with h5py.File(source) as src, h5py.File(bare, "w") as dst:
        src.copy(src["data"], dst, name="data")  # the same demos, without the spec beside them
    assert aimbot_main(["augment", str(bare), str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "--spec: is missing" in err and f"aimbot inspect {bare} --write-spec spec.toml" in err
