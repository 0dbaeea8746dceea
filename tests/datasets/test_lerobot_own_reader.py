"""aimbot's LeRobot outputs loaded by LeRobot's own ``LeRobotDataset``: lerobot 0.7.x and 0.4.x read v3.0, 0.3.x v2.1.

LeRobot pins torch < 2.11 and its own datasets/pandas versions, so each version lives in an isolated venv built by
``make .venv-lerobot-v30`` / ``make .venv-lerobot-v21`` (``make install`` and ``make test`` build both). A dataset is
written here with aimbot; ``lerobot_dump.py`` loads it there, offline, and dumps every frame LeRobot returns;
the test compares each value with what was written.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("pyarrow", reason="pyarrow is needed for LeRobot datasets (pip install aimbot[datasets])")
pytest.importorskip("av", reason="PyAV is needed for LeRobot videos (pip install aimbot[datasets])")

from aimbot.datasets.episode import Episode  # noqa: E402
from aimbot.datasets.job import open_sink  # noqa: E402
from aimbot.datasets.lerobot import (  # noqa: E402
    OPENPI_LIBERO_FORMAT,
    LeRobotFormat,
    LeRobotReader,
    LeRobotWriter,
    frame_stats,
    with_feature_metadata,
)
from aimbot.datasets.video import DepthQuantization, VideoCodec  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
DUMP = Path(__file__).with_name("lerobot_dump.py")
# Each reader by label: the format written, LeRobot's venv, its version. "v3.0@0.7" is today's LeRobot (PyPI's newest,
# Python 3.12), which returns depth in millimetres (its default unit) where the feature records depth_unit.
VENVS = {"v3.0": ".venv-lerobot-v30", "v2.1": ".venv-lerobot-v21", "v3.0@0.7": ".venv-lerobot-v07"}
LEROBOT = {"v3.0": "0.4.", "v2.1": "0.3.", "v3.0@0.7": "0.7."}
H, W = 32, 48
LENGTHS = {0: 6, 1: 4, 2: 5}
TASKS = ["pick up the black bowl and place it on the plate", "open the top drawer"]
QUANT = DepthQuantization(0.1, 4.0)


def smooth(n: int, seed: int) -> np.ndarray:
    """Gentle gradients that move per frame: what a video codec keeps within a few levels."""
    yy, xx = np.mgrid[0:H, 0:W].astype(np.float64)
    t = np.arange(n, dtype=np.float64)[:, None, None]
    img = np.empty((n, H, W, 3), np.uint8)
    img[..., 0] = np.round(40 + 3 * xx + 6 * t + 10 * seed)
    img[..., 1] = np.round(60 + 4 * yy + 3 * t)
    img[..., 2] = np.round(200 - 2 * xx - yy)
    return img


def make_episode(i: int) -> Episode:
    n = LENGTHS[i]
    rng = np.random.default_rng(i)
    yy, xx = np.mgrid[0:H, 0:W]
    depth = 0.5 + 0.03 * xx + 0.02 * yy + 0.05 * np.arange(n)[:, None, None]
    return Episode(
        index=i,
        columns={
            "image": smooth(n, i),
            "wrist_image": smooth(n, i + 3),
            "depth": depth.astype(np.float32),
            "state": rng.normal(size=(n, 8)).astype(np.float32),
            "actions": rng.normal(size=(n, 7)).astype(np.float32),
            "cam_from_world": np.broadcast_to(np.eye(4, dtype=np.float32), (n, 4, 4)).copy(),
        },
        task=TASKS[i % 2],
    )


HORIZON = 10  # openpi's LIBERO action horizon: every load asks for action chunks the way openpi does


def write_datasets(version: str, base: Path) -> dict[str, tuple[Path, list[Episode], float, bool]]:
    """The datasets checked for ``version``: name -> (root, episodes as written, fps, images as video)."""
    cases: dict[str, tuple[Path, list[Episode], float, bool]] = {}
    fmt = LeRobotFormat(version=version, fps=15, codec=VideoCodec(crf=10), depth_quant=QUANT)
    cases["video"] = (base / "video", write(base / "video", fmt), 15.0, True)
    fmt = LeRobotFormat(version=version, fps=10, images="image", depth="image")
    cases["png"] = (base / "png", write(base / "png", fmt, order=(0, 1, 2)), 10.0, False)
    cases["openpi"] = (base / "openpi", write_openpi_libero(base / "openpi", version), 20.0, False)
    return cases


def lerobot_dump(version: str, roots: list[Path], base: Path) -> list[tuple[dict, Any]]:
    """Load ``roots`` with LeRobot ``version`` (one process, offline); per root its meta.json and frames.npz.

    Skips, naming the make target, when that LeRobot venv is not built (``make install`` builds it)."""
    venv = REPO / VENVS[version]
    if not (venv / ".installed").is_file():
        pytest.skip(f"LeRobot's own reader for {version} is not installed: run `make {VENVS[version]}`")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    env |= {"HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1", "HF_HOME": str(base / "hf-home")}
    outs = [root.with_name(root.name + "-dump") for root in roots]
    pairs = [str(x) for root, out in zip(roots, outs, strict=True) for x in (root, out)]
    cmd = [str(venv / "bin/python"), str(DUMP), *pairs, "--delta", f"actions={HORIZON}"]
    run = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, f"LeRobot {version} could not load {roots}:\n{run.stderr[-4000:]}"
    loaded = []
    for out in outs:
        meta = json.loads((out / "meta.json").read_text())
        assert meta["lerobot_version"].startswith(LEROBOT[version]), meta["lerobot_version"]
        assert meta["codebase_version"] == version.split("@")[0]
        loaded.append((meta, np.load(out / "frames.npz")))
    return loaded


@pytest.fixture(scope="module")
def lerobot_loads(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """``load(version)`` -> {case: (meta, frames, root, episodes, fps, video)}, one LeRobot process per version."""
    cache: dict[str, dict[str, tuple[dict, Any, Path, list[Episode], float, bool]]] = {}

    def load(version: str) -> dict[str, tuple[dict, Any, Path, list[Episode], float, bool]]:
        if version not in cache:
            if not (REPO / VENVS[version] / ".installed").is_file():
                lerobot_dump(version, [], REPO)  # skips, naming the make target
            base = tmp_path_factory.mktemp(f"lerobot-{version}")
            cases = write_datasets(version.split("@")[0], base)
            dumps = lerobot_dump(version, [root for root, *_ in cases.values()], base)
            cache[version] = {name: (*dump, *case) for (name, case), dump in zip(cases.items(), dumps, strict=True)}
        return cache[version]

    return load


def write(root: Path, fmt: LeRobotFormat, order: tuple[int, ...] = (2, 0, 1)) -> list[Episode]:
    """Write episodes out of order with unknown tasks (finalize assigns task indices and offsets)."""
    writer = LeRobotWriter(root, fmt)
    for i in order:
        writer.write_episode(make_episode(i))
    writer.finalize({"aimbot": {"style": {"name": "default"}}})
    return [make_episode(i) for i in sorted(LENGTHS)]


def expected_frames(episodes: list[Episode], fps: float) -> dict[str, np.ndarray]:
    """Every column over the whole dataset, in LeRobot's frame order (episode, then frame)."""
    cols = {k: np.concatenate([e.columns[k] for e in episodes]) for k in episodes[0].columns}
    cols["episode_index"] = np.concatenate([np.full(e.length, e.index) for e in episodes])
    cols["frame_index"] = np.concatenate([np.arange(e.length) for e in episodes])
    cols["index"] = np.arange(len(cols["frame_index"]))
    cols["timestamp"] = (cols["frame_index"] / np.float32(fps)).astype(np.float32)
    return cols


def check_dataset(
    meta: dict, frames: Any, root: Path, episodes: list[Episode], fps: float, *, video: bool, millimetres: bool
) -> None:
    """``millimetres``: the reader returns depth (and its statistics) in millimetres, as LeRobot 0.6+ does."""
    want = expected_frames(episodes, fps)
    reader = LeRobotReader(root)
    n = sum(e.length for e in episodes)
    assert (meta["fps"], meta["num_frames"], meta["len"], meta["num_episodes"]) == (fps, n, n, len(episodes))
    # the prompt a policy trains on, per frame
    assert meta["tasks"] == [e.task for e in episodes for _ in range(e.length)]
    for key in ("episode_index", "frame_index", "index"):
        np.testing.assert_array_equal(frames[key], want[key], err_msg=key)
    np.testing.assert_allclose(frames["timestamp"], want["timestamp"], atol=1e-6)
    assert set(frames["task_index"]) == {0, 1}
    for key in ("state", "cam_from_world"):
        if key in want:
            np.testing.assert_array_equal(frames[key], want[key], err_msg=key)
    check_action_chunks(frames, episodes)
    # RGB: LeRobot returns (C, H, W) float32 in [0, 1]
    for key in ("image", "wrist_image"):
        got = frames[key].transpose(0, 2, 3, 1) * 255.0
        err = np.abs(got - want[key].astype(np.float64))
        if video:  # lossy H.264, 4:2:0; the same frames as aimbot's own reader decodes (no frame shifted)
            assert err.mean() < 3 and err.max() < 16, (key, err.mean(), err.max())
            ours = np.concatenate([reader.read_episode(e.index).columns[key] for e in episodes]).astype(np.float64)
            assert np.abs(got - ours).max() < 3, (key, np.abs(got - ours).max())
        else:  # PNG: exact
            assert err.max() < 1e-3, (key, err.max())
    depth = frames["depth"]
    if millimetres:  # LeRobot 0.6+ dequantises depth videos itself; either storage comes back in millimetres
        assert depth.shape == (n, 1, H, W)
        metres = QUANT.dequantize(QUANT.quantize(want["depth"]), zero_is_hole=False) if video else want["depth"]
        np.testing.assert_allclose(depth[:, 0], np.float32(metres) * 1000.0, atol=0.51 if video else 1e-3)
    elif video:  # LeRobot decodes the 12-bit gray video to RGB: 3 equal channels holding code / 4095 at 8 bits
        assert depth.shape == (n, 3, H, W)
        np.testing.assert_array_equal(depth[:, 0], depth[:, 2])
        codes = QUANT.quantize(want["depth"]).astype(np.float64)
        # 12 -> 8 bits; a "limited range" stream would be off by up to 16/255 and clip
        assert np.abs(depth[:, 0] - codes / 4095).max() < 1.5 / 255
    else:  # float32 TIFF: metres
        assert depth.shape == (n, 1, H, W)
        np.testing.assert_array_equal(depth[:, 0], want["depth"])
    # features and episodes metadata
    feats = meta["features"]
    assert feats["depth"]["info"]["is_depth_map"] is True
    assert {feats[k]["dtype"] for k in ("image", "wrist_image", "depth")} == ({"video"} if video else {"image"})
    assert [ep["length"] for ep in meta["episodes"]] == [e.length for e in episodes]
    assert [ep["tasks"] for ep in meta["episodes"]] == [[e.task] for e in episodes]
    # statistics LeRobot normalises with: every feature, over all frames
    stats = meta["stats"]
    for key in ("state", "actions", "cam_from_world", "image", "depth"):
        assert {"min", "max", "mean", "std", "count"} <= set(stats[key]), key
        kind = "depth" if key == "depth" else "image" if "image" in key else "numeric"
        ref = frame_stats(want[key], kind)
        scale = 1000.0 if millimetres and key == "depth" else 1.0
        for name in ("min", "max", "mean", "std"):
            np.testing.assert_allclose(
                np.asarray(stats[key][name], dtype=np.float64).ravel(), scale * ref[name].ravel(), rtol=1e-5, atol=1e-6,
                err_msg=f"{key} {name}",
            )  # fmt: skip
        assert np.asarray(stats[key]["count"]).ravel()[0] == n


def check_action_chunks(frames: Any, episodes: list[Episode]) -> None:
    """Frame t's chunk is actions t .. t+9 of its episode, the last one repeated past the end (padding)."""
    start = 0
    for e in episodes:
        for t in range(e.length):
            steps = np.arange(t, t + HORIZON)
            chunk = e.columns["actions"][np.minimum(steps, e.length - 1)]
            np.testing.assert_array_equal(frames["actions"][start + t], chunk)
            np.testing.assert_array_equal(frames["actions_is_pad"][start + t], steps >= e.length)
        start += e.length


@pytest.mark.parametrize("version", ["v3.0", "v3.0@0.7", "v2.1"])
@pytest.mark.parametrize("case", ["video", "png"])
def test_lerobot_loads_every_value(lerobot_loads, version, case):
    meta, frames, root, episodes, fps, video = lerobot_loads(version)[case]
    check_dataset(meta, frames, root, episodes, fps, video=video, millimetres=version == "v3.0@0.7")


def libero_like_episode(i: int) -> Episode:
    """The robomimic/LIBERO keys that ``to_openpi_libero`` maps to openpi's features."""
    n = LENGTHS[i]
    rng = np.random.default_rng(10 + i)
    return Episode(
        index=i,
        columns={
            "obs/agentview_rgb": smooth(n, i),
            "obs/eye_in_hand_rgb": smooth(n, i + 5),
            "obs/ee_states": rng.normal(size=(n, 6)).astype(np.float32),
            "obs/gripper_states": rng.normal(size=(n, 2)).astype(np.float32),
            "actions": rng.normal(size=(n, 7)).astype(np.float32),
        },
        task=TASKS[i % 2],
    )


def write_openpi_libero(root: Path, version: str) -> list[Episode]:
    """What ``aimbot augment --layout openpi-libero`` writes from a LIBERO HDF5 source (20 Hz control)."""
    source = {"format": "hdf5", "fps": 20.0, "tasks": TASKS}
    sink_format = "lerobot-v21" if version == "v2.1" else "lerobot-v30"
    writer, layout = open_sink(root, sink_format, source, layout="openpi-libero")
    episodes = [layout(libero_like_episode(i)) for i in sorted(LENGTHS)]
    for episode in episodes:
        writer.write_episode(episode)
    writer.finalize({})
    return episodes


@pytest.mark.parametrize("version", ["v3.0", "v3.0@0.7", "v2.1"])
def test_openpi_libero_layout_is_written_at_the_source_rate_and_loads_as_openpi_does(lerobot_loads, version):
    """LIBERO's HDF5 data are 20 Hz, and the layout says so. openpi asks LeRobot for action chunks as
    ``t / fps`` offsets, so the chunk is the next frames at any rate; the true rate keeps time-based uses
    (video playback, replay, mixing with other datasets) right."""
    meta, frames, root, episodes, fps, _ = lerobot_loads(version)["openpi"]
    version = version.split("@")[0]
    assert OPENPI_LIBERO_FORMAT.fps == fps == 20.0  # the layout's own default is LIBERO's rate too
    info = json.loads((root / "meta/info.json").read_text())
    assert info["fps"] == 20.0 and info["robot_type"] == "panda"
    assert meta["fps"] == 20
    assert meta["tasks"] == [e.task for e in episodes for _ in range(e.length)]
    want = expected_frames(episodes, 20.0)
    np.testing.assert_allclose(frames["timestamp"], want["timestamp"], atol=1e-6)
    for key in ("image", "wrist_image"):
        np.testing.assert_array_equal(np.rint(frames[key].transpose(0, 2, 3, 1) * 255), want[key], err_msg=key)
    np.testing.assert_array_equal(frames["state"], want["state"])
    check_action_chunks(frames, episodes)


def test_docs_state_the_rate_the_openpi_layout_writes():
    """docs/datasets-formats.md's openpi row names the rate written, not openpi's relabelled 10."""
    row = next(
        line for line in (REPO / "docs/datasets-formats.md").read_text().splitlines() if line.startswith("| openpi")
    )
    assert "fps 10" not in row and "the source's rate" in row, row
    assert f"{OPENPI_LIBERO_FORMAT.fps:g} Hz" in row, row


def test_drawable_output_loads_in_lerobot_and_gives_back_every_input(regenerated, augmented_v30, tmp_path):
    """``aimbot augment --format lerobot-v30 --keep-raw`` on a regenerated dataset: a "drawable" output. Its
    ``info.json`` spec finds, in the output's own features, the same cameras (K, cam_from_world, layout),
    depth, unaugmented RGB, EE pose and gripper as the source's spec in the source; LeRobot loads it."""
    from aimbot.datasets.hdf5 import Hdf5Reader
    from aimbot.datasets.spec import episode_inputs, load_spec, parse_spec

    source, spec_path = regenerated
    reader = Hdf5Reader(source)
    out = augmented_v30
    info = json.loads((out / "meta/info.json").read_text())
    drawable = with_feature_metadata(info)["aimbot"]["drawable"]
    assert drawable["rgb_has_cues"] is False
    spec = parse_spec(drawable["spec"], source="info.json")
    source_spec = load_spec(spec_path)
    assert {c.rgb for c in spec.cameras.values()} == {c.rgb + "_raw" for c in source_spec.cameras.values()}
    out_reader = LeRobotReader(out)
    for out_index, src_index in enumerate(reader.episode_indices()):
        want_cams, want_ee = episode_inputs(source_spec, reader.read_episode(src_index), reader.metadata)
        got_cams, got_ee = episode_inputs(spec, out_reader.read_episode(out_index))  # no source metadata
        for name, want in want_cams.items():
            got = got_cams[name]
            assert (got.kind, got.orientation, got.depth_scale) == (want.kind, want.orientation, want.depth_scale)
            np.testing.assert_array_equal(got.camera.K, want.camera.K)
            np.testing.assert_array_equal(got.camera.cam_from_world, want.camera.cam_from_world)
            # 12-bit log codes: within half a code step of the depth; code 0 (at or below depth_min) = no reading
            q = DepthQuantization.from_info(info["features"][spec.cameras[name].depth]["info"])
            lo, hi = np.log(q.depth_min + q.shift), np.log(q.depth_max + q.shift)
            step = (want.depth + q.shift) * (hi - lo) / 4095
            seen = (want.depth > q.depth_min) & (want.depth < q.depth_max)
            assert np.all(np.abs(got.depth - want.depth)[seen] <= 0.51 * step[seen] + 1e-6), name
            assert np.abs(got.rgb.astype(int) - want.rgb).mean() < 4  # H.264 of the raw frames
        np.testing.assert_array_equal(got_ee.position, want_ee.position)
        np.testing.assert_array_equal(got_ee.is_open, want_ee.is_open)
    ((meta, frames),) = lerobot_dump("v3.0", [out], tmp_path)
    n = sum(reader.episode_length(i) for i in reader.episode_indices())
    assert meta["num_frames"] == n and with_feature_metadata(meta["info"])["aimbot"]["drawable"] == drawable
    for cam in spec.cameras.values():
        assert meta["features"][cam.depth]["info"]["is_depth_map"] is True
        assert frames[cam.depth].shape[0] == frames[cam.rgb].shape[0] == n
    for key in {c.K for c in spec.cameras.values()} | {c.cam_from_world for c in spec.cameras.values()}:
        if isinstance(key, str):
            assert frames[key].shape[1:] in ((3, 3), (4, 4)), key
