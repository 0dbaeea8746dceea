"""LeRobot v2.1 / v3.0 writer and reader, checked with pyarrow, PyAV and Pillow directly."""

import io
import json

import numpy as np
import pytest

pa = pytest.importorskip("pyarrow", reason="pyarrow is needed for LeRobot datasets (pip install aimbot[datasets])")
av = pytest.importorskip("av", reason="PyAV is needed for LeRobot videos (pip install aimbot[datasets])")
import pyarrow.parquet as pq  # noqa: E402
from PIL import Image  # noqa: E402

from aimbot.datasets.episode import DatasetError, Episode  # noqa: E402
from aimbot.datasets.lerobot import (  # noqa: E402
    OPENPI_LIBERO_FORMAT,
    LeRobotFormat,
    LeRobotReader,
    LeRobotWriter,
    aggregate_stats,
    frame_stats,
    to_openpi_libero,
)
from aimbot.datasets.video import DepthQuantization, VideoCodec  # noqa: E402

H, W = 16, 24
LENGTHS = {0: 5, 1: 3, 2: 4}
TASKS = ["pick the cube", "open the drawer"]


def smooth(n, seed):
    yy, xx = np.mgrid[0:H, 0:W]
    img = np.empty((n, H, W, 3), np.uint8)
    for t in range(n):
        img[t, ..., 0] = (xx * 8 + 30 * t + 40 * seed) % 256
        img[t, ..., 1] = (yy * 10 + 5 * t) % 256
        img[t, ..., 2] = 90
    return img


def make_episode(i, n=None):
    n = LENGTHS[i] if n is None else n
    rng = np.random.default_rng(i)
    return Episode(
        index=i,
        columns={
            "image": smooth(n, i),
            "wrist_image": smooth(n, i + 10),
            "depth": rng.uniform(0.3, 2.0, (n, H, W)).astype(np.float32),
            "state": rng.normal(size=(n, 8)).astype(np.float32),
            "actions": rng.normal(size=(n, 7)).astype(np.float32),
            "cam_from_world": np.broadcast_to(np.eye(4, dtype=np.float32), (n, 4, 4)).copy(),
        },
        task=TASKS[i % 2],
    )


def write(root, fmt, order=(2, 0, 1), tasks=()):
    w = LeRobotWriter(root, fmt, tasks=tasks)
    for i in order:
        w.write_episode(make_episode(i))
    w.finalize({"aimbot": {"style": {"name": "default"}, "version": "0.1.0"}})
    return w


def video_frames(path, start=None, end=None):
    with av.open(str(path)) as c:
        s = c.streams.video[0]
        frames = []
        for f in c.decode(s):
            t = float(f.time)
            if (start is None or t >= start - 1e-3) and (end is None or t < end - 1e-3):
                frames.append(f.to_ndarray(format="gray12le" if s.codec_context.pix_fmt == "gray12le" else "rgb24"))
        return s.codec_context.name, s.codec_context.pix_fmt, np.stack(frames)


def test_v21_videos_read_back_with_pyarrow_and_pyav(tmp_path):
    fmt = LeRobotFormat(version="v2.1", fps=10, codec=VideoCodec(crf=5), depth_quant=DepthQuantization(0.1, 4.0))
    write(tmp_path, fmt, tasks=TASKS)
    info = json.loads((tmp_path / "meta/info.json").read_text())
    assert info["codebase_version"] == "v2.1" and info["fps"] == 10
    assert info["total_episodes"] == 3 and info["total_frames"] == 12 and info["total_tasks"] == 2
    assert info["features"]["image"]["dtype"] == "video"
    assert info["features"]["depth"]["info"]["is_depth_map"] is True
    assert info["features"]["depth"]["info"]["video.depth_max"] == 4.0
    assert info["features"]["cam_from_world"]["shape"] == [4, 4]
    assert info["aimbot"]["version"] == "0.1.0"
    tasks = [json.loads(line) for line in (tmp_path / "meta/tasks.jsonl").read_text().splitlines()]
    assert tasks == [{"task_index": 0, "task": TASKS[0]}, {"task_index": 1, "task": TASKS[1]}]
    episodes = [json.loads(line) for line in (tmp_path / "meta/episodes.jsonl").read_text().splitlines()]
    assert [(e["episode_index"], e["length"], e["tasks"]) for e in episodes] == [
        (0, 5, [TASKS[0]]),
        (1, 3, [TASKS[1]]),
        (2, 4, [TASKS[0]]),
    ]
    offset = 0
    for i, n in LENGTHS.items():
        src = make_episode(i)
        table = pq.read_table(tmp_path / f"data/chunk-000/episode_{i:06d}.parquet")
        assert table.num_rows == n
        np.testing.assert_array_equal(np.stack(table["state"].to_numpy(zero_copy_only=False)), src.columns["state"])
        np.testing.assert_array_equal(table["index"].to_numpy(), np.arange(offset, offset + n))
        np.testing.assert_array_equal(table["frame_index"].to_numpy(), np.arange(n))
        np.testing.assert_allclose(table["timestamp"].to_numpy(), np.arange(n) / 10, atol=1e-6)
        assert set(table["task_index"].to_numpy()) == {i % 2}
        offset += n
        codec, pix, frames = video_frames(tmp_path / f"videos/chunk-000/image/episode_{i:06d}.mp4")
        assert (codec, pix) == ("h264", "yuv420p") and frames.shape == (n, H, W, 3)
        assert np.abs(frames.astype(int) - src.columns["image"]).mean() < 8
        codec, pix, codes = video_frames(tmp_path / f"videos/chunk-000/depth/episode_{i:06d}.mp4")
        assert (codec, pix) == ("hevc", "gray12le")
        np.testing.assert_array_equal(codes, DepthQuantization(0.1, 4.0).quantize(src.columns["depth"]))
    # statistics: per-episode, image stats per channel in [0, 1]
    stats = [json.loads(line) for line in (tmp_path / "meta/episodes_stats.jsonl").read_text().splitlines()]
    img = make_episode(1).columns["image"] / 255.0
    s1 = next(s for s in stats if s["episode_index"] == 1)["stats"]["image"]
    np.testing.assert_allclose(np.asarray(s1["mean"]).ravel(), img.reshape(-1, 3).mean(0), rtol=1e-9)
    assert np.asarray(s1["std"]).shape == (3, 1, 1) and s1["count"] == [3]
    # our reader
    r = LeRobotReader(tmp_path)
    ep = r.read_episode(2)
    assert ep.task == TASKS[0] and ep.length == 4
    np.testing.assert_array_equal(ep.columns["actions"], make_episode(2).columns["actions"])
    np.testing.assert_array_equal(ep.columns["cam_from_world"], make_episode(2).columns["cam_from_world"])
    assert np.abs(ep.columns["depth"] - make_episode(2).columns["depth"]).max() < 2e-3


def test_openpi_libero_features_inline_png(tmp_path):
    n = 4
    rng = np.random.default_rng(0)
    quat = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    src = Episode(
        0,
        {
            "obs/agentview_rgb": smooth(n, 0),
            "obs/eye_in_hand_rgb": smooth(n, 1),
            "obs/agentview_rgb_raw": smooth(n, 2),
            "obs/robot0_eef_pos": rng.normal(size=(n, 3)),
            "obs/robot0_eef_quat": quat,
            "obs/gripper_states": rng.normal(size=(n, 2)),
            "actions": rng.normal(size=(n, 7)),
        },
        task="pick up the black bowl",
    )
    ep = to_openpi_libero(src)
    assert set(ep.columns) == {"image", "image_raw", "wrist_image", "state", "actions"}
    np.testing.assert_array_equal(ep.columns["image"], src.columns["obs/agentview_rgb"][:, ::-1, ::-1])
    w = LeRobotWriter(tmp_path, OPENPI_LIBERO_FORMAT)
    w.write_episode(ep)
    w.finalize({})
    info = json.loads((tmp_path / "meta/info.json").read_text())
    assert info["robot_type"] == "panda" and info["fps"] == 20 and info["video_path"] is None
    assert info["features"]["image"] == {
        "dtype": "image",
        "shape": [H, W, 3],
        "names": ["height", "width", "channel"],
    }
    assert info["features"]["state"] == {"dtype": "float32", "shape": [8], "names": ["state"]}
    assert info["features"]["actions"]["shape"] == [7]
    table = pq.read_table(tmp_path / "data/chunk-000/episode_000000.parquet")
    hf = json.loads(table.schema.metadata[b"huggingface"])["info"]["features"]
    assert hf["image"] == {"_type": "Image"}
    cell = table["image"][2].as_py()
    png = np.asarray(Image.open(io.BytesIO(cell["bytes"])))
    np.testing.assert_array_equal(png, ep.columns["image"][2])
    state = np.stack(table["state"].to_numpy(zero_copy_only=False))
    np.testing.assert_array_equal(state[:, :3], src.columns["obs/robot0_eef_pos"].astype(np.float32))
    np.testing.assert_array_equal(state[:, 6:], src.columns["obs/gripper_states"].astype(np.float32))


def test_v30_many_episodes_per_file(tmp_path):
    fmt = LeRobotFormat(version="v3.0", fps=10, codec=VideoCodec(crf=5))
    write(tmp_path, fmt)
    assert not (tmp_path / ".staging").exists()
    info = json.loads((tmp_path / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_frames"] == 12
    assert info["data_path"] == "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
    data = pq.read_table(tmp_path / "data/chunk-000/file-000.parquet")
    assert data.num_rows == 12
    assert pq.ParquetFile(tmp_path / "data/chunk-000/file-000.parquet").num_row_groups == 3  # one per episode
    np.testing.assert_array_equal(data["index"].to_numpy(), np.arange(12))
    episodes = pq.read_table(tmp_path / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["episode_index"] for e in episodes] == [0, 1, 2]
    tasks = pq.read_table(tmp_path / "meta/tasks.parquet").to_pylist()
    # tasks in order of first appearance over episode indices
    assert tasks == [{"task_index": 0, "task": TASKS[0]}, {"task_index": 1, "task": TASKS[1]}]
    video = tmp_path / "videos/image/chunk-000/file-000.mp4"
    for e in episodes:
        i, n = e["episode_index"], e["length"]
        assert (e["dataset_from_index"], e["dataset_to_index"]) == (
            sum(LENGTHS[j] for j in range(i)),
            sum(LENGTHS[j] for j in range(i + 1)),
        )
        rows = data.filter(pa.compute.equal(data["episode_index"], i))
        np.testing.assert_array_equal(
            np.stack(rows["actions"].to_numpy(zero_copy_only=False)), make_episode(i).columns["actions"]
        )
        _, _, frames = video_frames(video, e["videos/image/from_timestamp"], e["videos/image/to_timestamp"])
        assert frames.shape[0] == n
        assert np.abs(frames.astype(int) - make_episode(i).columns["image"]).mean() < 8
        assert e["stats/actions/count"] == [n]
    stats = json.loads((tmp_path / "meta/stats.json").read_text())
    allact = np.concatenate([make_episode(i).columns["actions"] for i in LENGTHS]).astype(np.float64)
    np.testing.assert_allclose(stats["actions"]["mean"], allact.mean(0), rtol=1e-6)
    np.testing.assert_allclose(stats["actions"]["std"], allact.std(0), rtol=1e-6)
    assert stats["actions"]["count"] == [12]
    r = LeRobotReader(tmp_path)
    for i in LENGTHS:
        ep = r.read_episode(i)
        assert ep.length == LENGTHS[i] and ep.task == TASKS[i % 2]
        assert np.abs(ep.columns["depth"] - make_episode(i).columns["depth"]).max() < 2e-3


def test_v30_resume_appends_new_files(tmp_path):
    fmt = LeRobotFormat(version="v3.0", fps=10)
    w = LeRobotWriter(tmp_path, fmt)
    w.write_episode(make_episode(0))
    w.finalize({})
    assert w.finished_episodes() == {0}
    w.write_episode(make_episode(1))
    w.write_episode(make_episode(2))
    w.finalize({})
    episodes = pq.read_table(tmp_path / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [(e["episode_index"], e["data/file_index"]) for e in episodes] == [(0, 0), (1, 1), (2, 1)]
    assert not (tmp_path / ".staging").exists()  # the finished dataset keeps no empty staging folder
    r = LeRobotReader(tmp_path)
    assert r.episode_indices() == [0, 1, 2]
    np.testing.assert_array_equal(r.read_episode(2).columns["index"], np.arange(8, 12))


def test_depth_as_tiff_images(tmp_path):
    fmt = LeRobotFormat(version="v3.0", images="image", depth="image")
    w = LeRobotWriter(tmp_path, fmt)
    src = make_episode(1)
    w.write_episode(src)
    w.finalize({})
    table = pq.read_table(tmp_path / "data/chunk-000/file-000.parquet")
    tiff = Image.open(io.BytesIO(table["depth"][0].as_py()["bytes"]))
    assert tiff.format == "TIFF"
    np.testing.assert_array_equal(np.asarray(tiff), src.columns["depth"][0])
    ep = LeRobotReader(tmp_path).read_episode(1)
    np.testing.assert_array_equal(ep.columns["depth"], src.columns["depth"])


def test_stats_aggregation_equals_pooled():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(5, 3)), rng.normal(size=(9, 3))
    agg = aggregate_stats([{"x": frame_stats(a, "numeric")}, {"x": frame_stats(b, "numeric")}])["x"]
    both = np.concatenate([a, b])
    np.testing.assert_allclose(agg["mean"], both.mean(0))
    np.testing.assert_allclose(agg["std"], both.std(0))
    np.testing.assert_allclose(agg["min"], both.min(0))
    assert agg["count"].tolist() == [14]


# --- corrupt inputs -------------------------------------------------------------------------------


def test_missing_column_and_truncated_parquet(tmp_path):
    write(tmp_path, LeRobotFormat(version="v2.1", images="image", depth="image"))
    path = tmp_path / "data/chunk-000/episode_000001.parquet"
    table = pq.read_table(path)
    pq.write_table(table.drop_columns(["actions"]), path)
    r = LeRobotReader(tmp_path)
    with pytest.raises(DatasetError, match=r"episode 1, key 'actions': column missing"):
        r.read_episode(1)
    path = tmp_path / "data/chunk-000/episode_000002.parquet"
    pq.write_table(pq.read_table(path).slice(0, 2), path)
    with pytest.raises(DatasetError, match=r"episode 2.*2 rows.*length 4"):
        r.read_episode(2)
    r.read_episode(0)  # untouched episode still reads


def test_undecodable_and_short_video(tmp_path):
    write(tmp_path, LeRobotFormat(version="v2.1"))
    (tmp_path / "videos/chunk-000/wrist_image/episode_000001.mp4").write_bytes(b"not a video at all" * 50)
    r = LeRobotReader(tmp_path)
    with pytest.raises(DatasetError, match=r"episode 1, key 'wrist_image'.*cannot be"):
        r.read_episode(1)
    # a video of the wrong length (episode 0's video under episode 2's name)
    src = tmp_path / "videos/chunk-000/image/episode_000000.mp4"
    (tmp_path / "videos/chunk-000/image/episode_000002.mp4").write_bytes(src.read_bytes())
    with pytest.raises(DatasetError, match=r"episode 2, key 'image'.*5 frames.*expected 4"):
        r.read_episode(2)


def test_not_a_dataset(tmp_path):
    with pytest.raises(DatasetError, match="meta/info.json"):
        LeRobotReader(tmp_path)


def test_mismatched_columns_rejected_by_writer(tmp_path):
    ep = make_episode(0)
    ep.columns["state"] = ep.columns["state"][:-1]
    with pytest.raises(DatasetError, match=r"episode 0, key 'state'"):
        LeRobotWriter(tmp_path).write_episode(ep)
    assert not (tmp_path / "meta/.episodes").exists()


def _encode_direct(path, frames, codec, pix_fmt, fmt, options=None):
    """Encode with PyAV directly (independent of aimbot.datasets.video)."""
    with av.open(str(path), "w") as c:
        s = c.add_stream(codec, rate=10)
        s.width, s.height, s.pix_fmt = frames.shape[2], frames.shape[1], pix_fmt
        s.options = options or {}
        for f in frames:
            for p in s.encode(av.VideoFrame.from_ndarray(f, format=fmt)):
                c.mux(p)
        for p in s.encode():
            c.mux(p)


def test_reads_hand_made_v30_dataset_with_depth_video(tmp_path):
    """A v3.0 dataset built with pyarrow and PyAV alone, as LeRobot lays it out (legacy depth marker,
    pandas-style tasks table), two episodes in one data file and one video file per key."""
    lengths = [4, 3]
    n = sum(lengths)
    rng = np.random.default_rng(5)
    rgb = smooth(n, 3)
    depth = rng.uniform(0.3, 2.0, (n, H, W))
    lo, hi = np.log(0.01 + 3.5), np.log(10.0 + 3.5)
    codes = np.rint((np.log(depth + 3.5) - lo) / (hi - lo) * 4095).astype(np.uint16)
    (tmp_path / "videos/cam/chunk-000").mkdir(parents=True)
    (tmp_path / "videos/cam_depth/chunk-000").mkdir(parents=True)
    _encode_direct(tmp_path / "videos/cam/chunk-000/file-000.mp4", rgb, "libx264", "yuv420p", "rgb24", {"crf": "5"})
    _encode_direct(
        tmp_path / "videos/cam_depth/chunk-000/file-000.mp4",
        codes,
        "libx265",
        "gray12le",
        "gray12le",
        {"x265-params": "lossless=1:log-level=error"},
    )
    ep_index = np.repeat([0, 1], lengths)
    frame_index = np.concatenate([np.arange(m) for m in lengths])
    state = rng.normal(size=(n, 3)).astype(np.float32)
    (tmp_path / "data/chunk-000").mkdir(parents=True)
    pq.write_table(
        pa.table(
            {
                "observation.state": pa.array(list(state), type=pa.list_(pa.float32())),
                "timestamp": pa.array(frame_index / 10, pa.float32()),
                "frame_index": pa.array(frame_index, pa.int64()),
                "episode_index": pa.array(ep_index, pa.int64()),
                "index": pa.array(np.arange(n), pa.int64()),
                "task_index": pa.array(np.zeros(n), pa.int64()),
            }
        ),
        tmp_path / "data/chunk-000/file-000.parquet",
    )
    (tmp_path / "meta/episodes/chunk-000").mkdir(parents=True)
    rows = []
    for i, m in enumerate(lengths):
        start = sum(lengths[:i])
        row = {
            "episode_index": i,
            "tasks": ["stack"],
            "length": m,
            "data/chunk_index": 0,
            "data/file_index": 0,
            "dataset_from_index": start,
            "dataset_to_index": start + m,
        }
        for key in ("cam", "cam_depth"):
            row |= {
                f"videos/{key}/chunk_index": 0,
                f"videos/{key}/file_index": 0,
                f"videos/{key}/from_timestamp": start / 10,
                f"videos/{key}/to_timestamp": (start + m) / 10,
            }
        rows.append(row)
    pq.write_table(pa.Table.from_pylist(rows), tmp_path / "meta/episodes/chunk-000/file-000.parquet")
    pq.write_table(pa.table({"task_index": [0], "__index_level_0__": ["stack"]}), tmp_path / "meta/tasks.parquet")
    scalar = {"shape": [1], "names": None}
    info = {
        "codebase_version": "v3.0",
        "fps": 10,
        "chunks_size": 1000,
        "data_path": "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet",
        "video_path": "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4",
        "features": {
            "cam": {
                "dtype": "video",
                "shape": [H, W, 3],
                "names": ["height", "width", "channels"],
                "info": {"video.codec": "h264", "video.pix_fmt": "yuv420p"},
            },
            "cam_depth": {
                "dtype": "video",
                "shape": [H, W, 1],
                "names": ["height", "width", "channels"],
                "info": {"video.codec": "hevc", "video.pix_fmt": "gray12le", "video.is_depth_map": True},
            },
            "observation.state": {"dtype": "float32", "shape": [3], "names": None},
            "timestamp": {"dtype": "float32", **scalar},
            "frame_index": {"dtype": "int64", **scalar},
            "episode_index": {"dtype": "int64", **scalar},
            "index": {"dtype": "int64", **scalar},
            "task_index": {"dtype": "int64", **scalar},
        },
    }
    (tmp_path / "meta/info.json").write_text(json.dumps(info))
    r = LeRobotReader(tmp_path)
    feats = r.features()
    assert feats["cam_depth"].kind == "depth" and feats["cam"].kind == "video"
    assert r.metadata["tasks"] == ["stack"]
    for i, m in enumerate(lengths):
        sl = slice(sum(lengths[:i]), sum(lengths[: i + 1]))
        ep = r.read_episode(i)
        assert ep.length == m and ep.task == "stack"
        np.testing.assert_array_equal(ep.columns["observation.state"], state[sl])
        assert np.abs(ep.columns["cam"].astype(int) - rgb[sl]).mean() < 8
        assert np.abs(ep.columns["cam_depth"] - depth[sl]).max() < 2e-3
    # an undecodable v3.0 video names the episode and the key
    (tmp_path / "videos/cam_depth/chunk-000/file-000.mp4").write_bytes(b"\x00" * 500)
    with pytest.raises(DatasetError, match=r"episode 1, key 'cam_depth'"):
        r.read_episode(1)


def test_image_stats_match_numpy_over_all_pixels():
    rng = np.random.default_rng(2)
    img = rng.integers(0, 256, (37, 5, 6, 3), dtype=np.uint8)  # more frames than one chunk
    s = frame_stats(img, "image")
    x = img.reshape(-1, 3) / 255.0
    for name, ref in (("min", x.min(0)), ("max", x.max(0)), ("mean", x.mean(0)), ("std", x.std(0))):
        assert s[name].shape == (3, 1, 1)
        np.testing.assert_allclose(s[name].ravel(), ref, rtol=1e-9, atol=1e-12)
    assert s["count"].tolist() == [37]
    d = rng.uniform(0.1, 2.0, (20, 4, 4))
    d[0, 0, 0] = np.nan
    sd = frame_stats(d, "depth")
    ref = np.where(np.isfinite(d), d, 0.0)
    np.testing.assert_allclose(sd["mean"].ravel(), [ref.mean()])
    np.testing.assert_allclose(sd["std"].ravel(), [ref.std()])


def test_known_frame_offsets_avoid_rewrites_and_stats_follow_fixes(tmp_path):
    offsets = {0: 0, 1: 5, 2: 8}
    w = LeRobotWriter(tmp_path, LeRobotFormat(version="v2.1"), tasks=TASKS, frame_offsets=offsets)
    for i in (1, 2, 0):
        w.write_episode(make_episode(i))
    before = {i: (tmp_path / f"data/chunk-000/episode_{i:06d}.parquet").stat().st_mtime_ns for i in LENGTHS}
    w.finalize({})
    after = {i: (tmp_path / f"data/chunk-000/episode_{i:06d}.parquet").stat().st_mtime_ns for i in LENGTHS}
    assert before == after  # nothing rewritten
    # without offsets, finalize rewrites index columns and their statistics
    root = tmp_path / "b"
    write(root, LeRobotFormat(version="v2.1"))
    stats = [json.loads(line) for line in (root / "meta/episodes_stats.jsonl").read_text().splitlines()]
    s2 = next(s for s in stats if s["episode_index"] == 2)["stats"]
    assert s2["index"]["min"] == [8] and s2["index"]["max"] == [11]
    table = pq.read_table(root / "data/chunk-000/episode_000002.parquet")
    np.testing.assert_array_equal(table["index"].to_numpy(), np.arange(8, 12))


def test_hugging_face_datasets_loads_v21_like_lerobot(tmp_path):
    """LeRobot v2.1 loads parquet files with HF `datasets` and its features: images must decode."""
    hf = pytest.importorskip("datasets", reason="optional independent reader: pip install 'datasets>=3,<4'")
    w = LeRobotWriter(tmp_path, OPENPI_LIBERO_FORMAT)
    src = make_episode(0)
    w.write_episode(src)
    w.finalize({})
    info = json.loads((tmp_path / "meta/info.json").read_text())
    feats = {}
    for key, ft in info["features"].items():
        if ft["dtype"] == "video":
            continue
        if ft["dtype"] == "image":
            feats[key] = hf.Image()
        elif ft["shape"] == [1]:
            feats[key] = hf.Value(ft["dtype"])
        elif len(ft["shape"]) == 1:
            feats[key] = hf.Sequence(length=ft["shape"][0], feature=hf.Value(ft["dtype"]))
        else:
            feats[key] = hf.Array2D(shape=tuple(ft["shape"]), dtype=ft["dtype"])
    ds = hf.load_dataset(
        "parquet",
        data_files=str(tmp_path / "data/chunk-000/episode_000000.parquet"),
        split="train",
        features=hf.Features(feats),
        cache_dir=str(tmp_path / "hf-cache"),
    )
    row = ds.with_format("numpy")[3]
    np.testing.assert_array_equal(row["image"], src.columns["image"][3])
    np.testing.assert_array_equal(row["cam_from_world"], src.columns["cam_from_world"][3])
    np.testing.assert_array_equal(row["state"], src.columns["state"][3])
