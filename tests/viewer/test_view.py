"""``aimbot view``: an episode logged to an .rrd file and read back with rerun's own reader (``rerun.chunk``).

The dataset is written with aimbot's own HDF5 writer from the analytic synthetic scene (a fixed camera stored
upside down with millimetre depth, a wrist camera riding on the end-effector), with its spec beside it as
``aimbot regenerate`` leaves it; the simulator-made datasets (regenerated, augmented to LeRobot) are viewed in
tests/datasets/test_view_datasets.py.
"""

from __future__ import annotations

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

from .rrd import read_rrd  # noqa: E402

H, W, T = 48, 64, 5

SPEC = """
[cameras.front]
rgb = "obs/front_image"
depth = "obs/front_depth"
depth_unit = "mm"
kind = "fixed"
orientation = "flip_vertical"
K = "attr:front_K"
cam_from_world = "obs/front_cam_from_world"

[cameras.wrist]
rgb = "obs/wrist_image"
depth = "obs/wrist_depth"
kind = "wrist"
K = "attr:wrist_K"
cam_from_world = "obs/wrist_cam_from_world"

[end_effector]
position = "obs/eef_pos"
rotation = "obs/eef_quat"
rotation_convention = "quat_xyzw"

[gripper]
key = "obs/gripper_qpos"
reduce = "difference"
threshold = 0.02
width = "obs/gripper_qpos"
width_reduce = "difference"
"""


def synthetic_episode(index: int) -> tuple[Episode, list[aimbot.EndEffector], aimbot.Camera]:
    scene = synthetic.Scene()
    fixed = synthetic.fixed_camera(W, H)
    ees, rgbs, depths, wrgbs, wdepths, wposes = [], [], [], [], [], []
    for t in range(T):
        ee = synthetic.gripper_pose(position=(0.06 - 0.02 * t, -0.12, 0.22 - 0.01 * index), is_open=t < 3)
        rgb, depth = scene.render(fixed)
        wrist = synthetic.wrist_camera(ee, W, H)
        wrgb, wdepth = scene.render(wrist)
        ees.append(ee)
        rgbs.append(rgb)
        depths.append(depth)
        wrgbs.append(wrgb)
        wdepths.append(wdepth)
        wposes.append(wrist.cam_from_world)
    depth_mm = np.rint(np.stack(depths) * 1000).astype(np.uint16)
    columns = {
        "obs/front_image": reorient(np.stack(rgbs), "flip_vertical").copy(),
        "obs/front_depth": reorient(depth_mm, "flip_vertical", channels=False).copy(),
        "obs/front_cam_from_world": np.broadcast_to(fixed.cam_from_world, (T, 4, 4)).copy(),
        "obs/wrist_image": np.stack(wrgbs),
        "obs/wrist_depth": np.stack(wdepths).astype(np.float32),
        "obs/wrist_cam_from_world": np.stack(wposes),
        "obs/eef_pos": np.stack([e.position for e in ees]),
        "obs/eef_quat": np.stack([e.quat for e in ees]),
        "obs/gripper_qpos": np.array([[0.04, -0.04] if e.is_open else [0.0, 0.0] for e in ees]),
        "actions": np.zeros((T, 7)),
    }
    return Episode(index, columns), ees, fixed


@pytest.fixture(scope="module")
def dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``scene.hdf5`` (demos 1 and 2) with ``scene.aimbot.toml`` beside it."""
    from aimbot.datasets.hdf5 import Hdf5Writer

    folder = tmp_path_factory.mktemp("view")
    path = folder / "scene.hdf5"
    fixed = synthetic.fixed_camera(W, H)
    wrist_k = synthetic.wrist_camera(synthetic.gripper_pose(), W, H).K
    writer = Hdf5Writer(path, data_attrs={"front_K": fixed.K.tolist(), "wrist_K": wrist_k.tolist()})
    for index in (1, 2):
        writer.write_episode(synthetic_episode(index)[0])
    writer.finalize({})
    (folder / "scene.aimbot.toml").write_text(SPEC)
    return path


def test_view_logs_images_depth_frustums_and_the_end_effector(dataset: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "episode.rrd"
    assert aimbot_main(["view", str(dataset), "--episode", "2", "--out", str(out)]) == 0
    last = capsys.readouterr().out.strip().splitlines()[-1]
    assert last == f"wrote {out} (open it with: rerun {out})"
    episode, ees, fixed = synthetic_episode(2)
    rrd = read_rrd(out)
    base = "/world/cameras/front/image"
    per_frame = [f"{base}/raw", f"{base}/augmented", f"{base}/depth", "/world/cameras/wrist/image/augmented"]
    per_frame += ["/world/end_effector/position", "/world/end_effector/pose", "/gripper/open", "/gripper/width_m"]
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
    ee = aimbot.EndEffector(positions, quats, is_open, gripper_width_m=np.where(is_open, 0.08, 0.0))
    expected = aimbot.render_batch(upright, depth_mm, fixed, ee, "fixed", "default", depth_scale=0.001)
    assert np.array_equal(augmented, expected) and (augmented != raw).any()
    assert tuple(augmented[3, 10, 20]) == tuple(expected[3, 10, 20])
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
    assert rrd.scalars("/gripper/open") == [1.0, 1.0, 1.0, 0.0, 0.0]
    assert rrd.scalars("/gripper/width_m") == pytest.approx([0.08, 0.08, 0.08, 0.0, 0.0])
    assert "drawn by aimbot view with style 'default'" in rrd.text("/description")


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
        (["--style", "nope"], "aimbot view: error: --style: is 'nope', not a preset name; use one of"),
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
    episode = synthetic_episode(1)[0]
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
