"""``aimbot view``: an episode logged to an .rrd file and read back with rerun's own reader (``rerun.chunk``).

The dataset is written with aimbot's own HDF5 writer from the analytic synthetic scene of
tests/datasets/test_spec.py (a fixed camera stored upside down with millimetre depth, a wrist camera riding on the
end-effector), with that spec beside it as ``aimbot regenerate`` leaves its spec; the simulator-made datasets
(regenerated, augmented to LeRobot) are viewed in tests/datasets/test_view_datasets.py.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import aimbot
from aimbot import synthetic
from aimbot.cli import main as aimbot_main
from aimbot.datasets.episode import Episode
from aimbot.datasets.spec import reorient

pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")
pytest.importorskip("rerun", reason="rerun-sdk is needed by aimbot view (pip install aimbot[view])")

from aimbot.viewer.recording import rerun_intrinsics  # noqa: E402

from ..datasets.test_spec import SPEC_TOML, H, T, W, scene_episode  # noqa: E402
from .rrd import read_rrd  # noqa: E402


def episode_of(index: int) -> tuple[Episode, list[aimbot.EndEffector], aimbot.Camera]:
    """test_spec's synthetic episode (a fixed camera stored upside down with millimetre depth, a wrist camera on
    the end-effector) under ``index``."""
    episode, fixed, ees, _ = scene_episode()
    return dataclasses.replace(episode, index=index), ees, fixed


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``scene.hdf5`` (demos 1 and 2) with ``scene.aimbot.toml`` (and its calibration file) beside it."""
    from aimbot.datasets.hdf5 import Hdf5Writer

    folder = tmp_path_factory.mktemp("view")
    path = folder / "scene.hdf5"
    episode, fixed, _, ee_from_cam = scene_episode()
    calibration = {"front": {"K": fixed.K.tolist()}, "wrist": {"ee_from_cam": ee_from_cam.tolist()}}
    (folder / "calib.json").write_text(json.dumps(calibration))
    writer = Hdf5Writer(path, data_attrs={"wrist_K": episode.attrs["wrist_K"]})  # the spec checks dataset attrs
    for index in (1, 2):
        writer.write_episode(episode_of(index)[0])
    writer.finalize({})
    (folder / "scene.aimbot.toml").write_text(SPEC_TOML)
    return path


def test_view_logs_images_depth_frustums_and_the_end_effector(dataset: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "episode.rrd"
    assert aimbot_main(["view", str(dataset), "--episode", "2", "--out", str(out)]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last == f"wrote {out} (open it with: rerun {out})"
    episode, ees, fixed = episode_of(2)
    rrd = read_rrd(out)
    base = "/world/cameras/front/image"
    per_frame = [f"{base}/raw", f"{base}/augmented", f"{base}/depth", "/world/cameras/wrist/image/augmented"]
    per_frame += ["/world/end_effector/position", "/world/end_effector/pose", "/gripper/open"]
    for entity in per_frame:
        assert rrd.frames(entity) == list(range(T)), entity
    # Raw images are upright (the stored flip undone); the augmented ones differ from them by the cue alone.
    raw = rrd.images(f"{base}/raw")
    upright = reorient(episode.columns["obs/front_image"], "flip_vertical")
    assert raw.shape == (T, H, W, 3) and np.array_equal(raw, upright)
    augmented = rrd.images(f"{base}/augmented")
    depth_mm = reorient(episode.columns["obs/front_depth"], "flip_vertical", channels=False)
    positions, quats = np.stack([e.position for e in ees]), np.stack([e.quat for e in ees])
    is_open = np.array([e.is_open for e in ees])
    ee = aimbot.EndEffector(positions, quats, is_open, "xyzw")
    expected = aimbot.render_batch(upright, depth_mm, fixed, ee, kind="fixed", style="default", depth_scale=0.001)
    assert np.array_equal(augmented, expected) and (augmented != raw).any()
    assert tuple(augmented[2, 10, 20]) == tuple(expected[2, 10, 20])
    # Depth keeps the stored millimetres, with meter = 1000 units per metre.
    depth, meter = rrd.depth(f"{base}/depth")
    assert meter == pytest.approx(1000.0)
    assert np.array_equal(depth, depth_mm)
    # The fixed camera's frustum: static pose (world_from_cam) and K moved to rerun's half-integer centres.
    translation, rotation = rrd.transform("/world/cameras/front", static=True)
    assert np.allclose(translation, fixed.world_from_cam[:3, 3]) and np.allclose(rotation, fixed.world_from_cam[:3, :3])
    K, resolution = rrd.pinhole(base)
    assert np.allclose(K, rerun_intrinsics(fixed.K)) and np.allclose(K[:2, 2], fixed.K[:2, 2] + 0.5)
    assert tuple(resolution) == (W, H)
    # The wrist camera moves: one pose per frame.
    wrist_translations = rrd.per_frame_transforms("/world/cameras/wrist")
    assert np.allclose(wrist_translations, [synthetic.wrist_camera(e, W, H).world_from_cam[:3, 3] for e in ees])
    # End-effector path and gripper over time.
    assert np.allclose(rrd.line_strip("/world/end_effector/path"), positions, atol=1e-6)
    assert np.allclose(rrd.points("/world/end_effector/position"), positions, atol=1e-6)
    assert rrd.scalars("/gripper/open") == [1.0, 1.0, 0.0]
    assert not [entity for entity, _ in rrd.rows if entity == "/gripper/width_m"]  # the spec gives no width
    assert "drawn by aimbot view with style 'default'" in rrd.text("/description")


def test_view_draws_a_cue_stack_frame_by_frame(dataset: Path, tmp_path: Path) -> None:
    """``aimbot view --style default+trajectory+axes``: each frame's extras from the episode's past positions."""
    out = tmp_path / "stack.rrd"
    style = "default+trajectory+axes"
    assert aimbot_main(["view", str(dataset), "--episode", "2", "--style", style, "--out", str(out)]) == 0
    episode, ees, fixed = episode_of(2)
    rrd = read_rrd(out)
    augmented = rrd.images("/world/cameras/front/image/augmented")
    upright = reorient(episode.columns["obs/front_image"], "flip_vertical")
    depth_mm = reorient(episode.columns["obs/front_depth"], "flip_vertical", channels=False)
    positions = np.stack([e.position for e in ees])
    for t, ee in enumerate(ees):
        inputs = aimbot.CueInputs(history=positions[:t])
        expected = aimbot.draw_cues(
            upright[t], depth_mm[t], fixed, ee, kind="fixed", style=style, inputs=inputs, depth_scale=0.001
        )
        assert np.array_equal(augmented[t], expected), t
        core = aimbot.draw_cues(upright[t], depth_mm[t], fixed, ee, kind="fixed", style="default", depth_scale=0.001)
        assert not np.array_equal(augmented[t], core), t  # the axes (and from frame 1 the trajectory) are drawn
    assert f"drawn by aimbot view with style {style!r}" in rrd.text("/description")


def test_view_defaults_to_the_first_episode_beside_the_dataset(dataset: Path, capsys) -> None:
    assert aimbot_main(["view", str(dataset)]) == 0
    out = dataset.with_name("scene_episode1.rrd")
    assert capsys.readouterr().out.strip().endswith(f"wrote {out} (open it with: rerun {out})")
    assert read_rrd(out).frames("/world/cameras/front/image/raw") == list(range(T))


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        (
            ["--episode", "7"],
            "aimbot view: error: --episode: 7 is not an episode of {dataset} (it has 1..2); pass one of those",
        ),
        (["--out", "x.png"], "aimbot view: error: --out: x.png has the extension '.png'; name a .rrd file"),
        (
            ["--style", "nope"],
            "aimbot view: error: --style: is 'nope': it names 'nope', neither a style preset nor an extra cue; join",
        ),
        (["--style", "default+trajectroy"], "aimbot view: error: --style: is 'default+trajectroy': it names"),
    ],
)
def test_view_errors_name_the_argument(dataset: Path, capsys, arguments: list[str], message: str) -> None:
    assert aimbot_main(["view", str(dataset), *arguments]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message.format(dataset=dataset)) and "Traceback" not in err and err.count("\n") == 1


def test_view_of_a_missing_dataset(tmp_path: Path, capsys) -> None:
    assert aimbot_main(["view", str(tmp_path / "none.hdf5")]) == 2
    assert capsys.readouterr().err.startswith(f"aimbot view: error: dataset: {tmp_path / 'none.hdf5'}: no such file")


def test_view_without_a_spec_logs_the_images_as_stored(dataset: Path, tmp_path: Path, capsys) -> None:
    import shutil

    bare = tmp_path / "bare.hdf5"
    shutil.copy(dataset, bare)  # no bare.aimbot.toml beside it
    out = tmp_path / "bare.rrd"
    assert aimbot_main(["view", str(bare), "--out", str(out)]) == 0
    assert "no spec: images as stored" in capsys.readouterr().out
    rrd = read_rrd(out)
    episode = episode_of(1)[0]
    assert np.array_equal(rrd.images("/images/obs_front_image/raw"), episode.columns["obs/front_image"])
    depth, meter = rrd.depth("/images/obs_front_image/depth")
    assert np.array_equal(depth, episode.columns["obs/front_depth"])
    assert not [entity for entity, _ in rrd.rows if entity.startswith(("/world/cameras", "/world/end_effector"))]


def test_view_without_rerun_says_how_to_install_it(dataset: Path, monkeypatch, capsys) -> None:
    import sys

    monkeypatch.setitem(sys.modules, "rerun", None)  # import rerun raises ImportError
    assert aimbot_main(["view", str(dataset)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("aimbot view: error: view: needs rerun-sdk, which is not installed (")
    assert err.rstrip().endswith("; pip install 'aimbot[view]' (or pip install rerun-sdk)")
