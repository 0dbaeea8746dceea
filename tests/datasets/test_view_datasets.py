"""``aimbot view`` on the datasets aimbot writes: a file from ``aimbot regenerate`` (robosuite demos replayed with
depth and cameras, its spec beside it: the cues are drawn) and ``aimbot augment`` outputs (LeRobot v3.0 with
``--keep-raw``: raw and the stored augmented frames; LeRobot v2.1 without: the stored augmented frames alone).
Each recording is read back with rerun's own reader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aimbot.cli import main as aimbot_main

h5py = pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")
pytest.importorskip("pyarrow", reason="pyarrow is needed for LeRobot datasets (pip install aimbot[datasets])")
pytest.importorskip("rerun", reason="rerun-sdk is needed by aimbot view (pip install aimbot[view])")

from aimbot.datasets.hdf5 import Hdf5Reader  # noqa: E402
from aimbot.datasets.job import augment_columns, augment_dataset, open_sink  # noqa: E402
from aimbot.datasets.lerobot import LeRobotReader  # noqa: E402
from aimbot.datasets.spec import load_spec, reorient  # noqa: E402
from aimbot.style import Style  # noqa: E402
from aimbot.viewer.recording import rerun_intrinsics  # noqa: E402

from ..viewer.rrd import read_rrd  # noqa: E402
from .conftest import HEIGHT, STEPS, WIDTH  # noqa: E402

AGENT, WRIST = "obs/agentview_image", "obs/robot0_eye_in_hand_image"
FIXED = "/world/cameras/agentview/image"


def test_view_of_a_regenerated_file_draws_the_cues_as_augment_does(regenerated, tmp_path: Path, capsys) -> None:
    source, spec_path = regenerated
    out = tmp_path / "regen.rrd"
    assert aimbot_main(["view", str(source), "--episode", "2", "--out", str(out)]) == 0  # spec found beside it
    assert capsys.readouterr().out.strip().splitlines()[-1] == f"wrote {out} (open it with: rerun {out})"
    reader, spec = Hdf5Reader(source), load_spec(spec_path)
    episode = reader.read_episode(2)
    rrd = read_rrd(out)
    assert rrd.frames(f"{FIXED}/raw") == list(range(STEPS))
    raw = rrd.images(f"{FIXED}/raw")
    assert raw.shape == (STEPS, HEIGHT, WIDTH, 3)
    assert np.array_equal(raw, episode.columns[AGENT][:, ::-1])  # regenerated images are bottom-up
    drawn = augment_columns(episode, spec, Style.preset("default"), reader.metadata)
    for camera, key in (("agentview", AGENT), ("robot0_eye_in_hand", WRIST)):
        augmented = rrd.images(f"/world/cameras/{camera}/image/augmented")
        assert np.array_equal(augmented, drawn[key][:, ::-1]), camera
    assert (rrd.images(f"{FIXED}/augmented") != raw).any()
    depth, meter = rrd.depth(f"{FIXED}/depth")
    assert meter == 1.0 and np.array_equal(depth, episode.columns["obs/agentview_depth"][:, ::-1])
    K, resolution = rrd.pinhole(FIXED)
    assert np.allclose(K, rerun_intrinsics(episode.columns["obs/agentview_K"][0])) and tuple(resolution) == (
        WIDTH, HEIGHT)  # fmt: skip
    world_from_cam = np.linalg.inv(episode.columns["obs/agentview_cam_from_world"][0])
    translation, rotation = rrd.transform("/world/cameras/agentview", static=True)
    assert np.allclose(translation, world_from_cam[:3, 3], atol=1e-6)
    assert np.allclose(rotation, world_from_cam[:3, :3], atol=1e-6)
    wrist = np.linalg.inv(episode.columns["obs/robot0_eye_in_hand_cam_from_world"])[:, :3, 3]
    assert np.allclose(rrd.per_frame_transforms("/world/cameras/robot0_eye_in_hand"), wrist, atol=1e-5)
    eef = episode.columns["obs/robot0_eef_pos"]
    assert np.allclose(rrd.line_strip("/world/end_effector/path"), eef, atol=1e-6)
    assert np.allclose(rrd.points("/world/end_effector/position"), eef, atol=1e-6)
    opened = (episode.columns["actions"][:, -1] < 0).astype(float)  # the regenerated spec's open rule
    assert rrd.scalars("/gripper/open") == opened.tolist() and 0 < opened.sum() < STEPS
    assert "drawn by aimbot view with style 'default'" in rrd.text("/description")


def test_view_of_an_augment_output_shows_its_stored_frames(augmented_v30: Path, tmp_path: Path) -> None:
    out = tmp_path / "v30.rrd"
    assert aimbot_main(["view", str(augmented_v30), "--out", str(out)]) == 0
    episode = LeRobotReader(augmented_v30).read_episode(0)
    rrd = read_rrd(out)
    assert np.array_equal(rrd.images(f"{FIXED}/raw"), reorient(episode.columns[AGENT + "_raw"], "flip_vertical"))
    assert np.array_equal(rrd.images(f"{FIXED}/augmented"), reorient(episode.columns[AGENT], "flip_vertical"))
    assert "stored in the dataset (aimbot augment, style 'default')" in rrd.text("/description")
    # --style draws again on the raw copies instead.
    assert aimbot_main(["view", str(augmented_v30), "--style", "plain_color", "--out", str(out)]) == 0
    assert "drawn by aimbot view with style 'plain_color'" in read_rrd(out).text("/description")


def test_view_of_an_augment_output_without_raw_images(regenerated, tmp_path: Path, capsys) -> None:
    source, spec = regenerated
    reader = Hdf5Reader(source)
    dataset = tmp_path / "v21"
    writer, layout = open_sink(dataset, "lerobot-v21", reader.metadata, images="image", spec=spec)
    augment_dataset(reader, writer, spec, "default", layout=layout, limit=1, progress=False)
    out = tmp_path / "v21.rrd"
    assert aimbot_main(["view", str(dataset), "--out", str(out)]) == 0
    rrd = read_rrd(out)
    stored = LeRobotReader(dataset).read_episode(0).columns["observation.images.agentview"]  # LeRobot's names
    assert np.array_equal(rrd.images(f"{FIXED}/augmented"), stored[:, ::-1])
    assert not [entity for entity, _ in rrd.rows if entity.endswith("/raw")]
    # Drawing again would draw over the stored cues: refused, naming --style.
    capsys.readouterr()
    assert aimbot_main(["view", str(dataset), "--style", "default", "--out", str(out)]) == 2
    assert capsys.readouterr().err.startswith("aimbot view: error: --style: ")
