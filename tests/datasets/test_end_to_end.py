"""Recorded demos -> regenerated with depth -> augmented -> each sink, read back with h5py, pyarrow,
Pillow and PyAV directly (not with aimbot's readers); plus kill-and-resume of the CLI job and the
Ray engine."""

from __future__ import annotations

import io
import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

h5py = pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")
pa = pytest.importorskip("pyarrow", reason="pyarrow is needed for LeRobot datasets (pip install aimbot[datasets])")
av = pytest.importorskip("av", reason="PyAV is needed for LeRobot videos (pip install aimbot[datasets])")

import pyarrow.parquet as pq  # noqa: E402
from PIL import Image  # noqa: E402

import aimbot  # noqa: E402
from aimbot.datasets.hdf5 import Hdf5Reader  # noqa: E402
from aimbot.datasets.job import augment_columns, augment_dataset, open_sink  # noqa: E402
from aimbot.datasets.spec import episode_inputs, load_spec  # noqa: E402

from .conftest import EPISODES, HEIGHT, STEPS, WIDTH, check_kill_9_ends, children, killed_at_exit  # noqa: E402

AGENT, WRIST = "obs/agentview_image", "obs/robot0_eye_in_hand_image"


def cue_expected(source: Path, spec_path: Path) -> dict[int, dict[str, np.ndarray]]:
    """Per demo and source RGB key: the frames where the core draws a cue (end-effector visible)."""
    reader, spec = Hdf5Reader(source), load_spec(spec_path)
    out = {}
    for index in reader.episode_indices():
        cameras, ee = episode_inputs(spec, reader.read_episode(index), reader.metadata)
        out[index] = {
            spec.cameras[name].rgb: aimbot.trace_batch(c.depth, c.camera, ee).start_visible
            for name, c in cameras.items()
        }
    return out


def source_columns(source: Path) -> dict[int, dict[str, np.ndarray]]:
    with h5py.File(source) as f:
        return {int(name[5:]): {k: f[f"data/{name}/{k}"][()] for k in ("actions", AGENT, WRIST, "obs/robot0_eef_pos")}
                for name in f["data"]}  # fmt: skip


def changed_frames(augmented: np.ndarray, raw: np.ndarray) -> np.ndarray:
    return np.any(augmented != raw, axis=(1, 2, 3))


def png_frames(column) -> np.ndarray:
    return np.stack([np.asarray(Image.open(io.BytesIO(item["bytes"])).convert("RGB")) for item in column.to_pylist()])


def video_frames(path: Path, start: float | None = None, end: float | None = None) -> np.ndarray:
    frames = []
    with av.open(str(path)) as container:
        for frame in container.decode(video=0):
            t = float(frame.time)
            if (start is None or t >= start - 1e-3) and (end is None or t < end - 1e-3):
                frames.append(frame.to_ndarray(format="rgb24"))
    return np.stack(frames)


def test_libero_hdf5_sink(regenerated, tmp_path: Path) -> None:
    source, spec = regenerated
    reader = Hdf5Reader(source)
    out = tmp_path / "libero.hdf5"
    writer, layout = open_sink(out, "libero-hdf5", reader.metadata)
    report = augment_dataset(reader, writer, spec, "default", keep_raw=True, layout=layout, progress=False)
    assert report.written == tuple(range(1, EPISODES + 1)) and report.verified.episodes == EPISODES
    expected, src = cue_expected(source, spec), source_columns(source)
    with h5py.File(out) as f:
        meta = json.loads(f["data"].attrs["aimbot"])
        assert meta["style"]["name"] == "default" and meta["style"]["parameters"]["line_width_px"] == 2.0
        assert json.loads(f["data"].attrs["env_args"])["env_name"] == "Lift"  # carried over for OpenVLA
        for i in range(1, EPISODES + 1):
            demo = f[f"data/demo_{i}"]
            np.testing.assert_array_equal(demo["actions"][()], src[i]["actions"])
            np.testing.assert_array_equal(demo["obs/ee_pos"][()], src[i]["obs/robot0_eef_pos"])
            assert demo["obs/ee_states"].shape == (STEPS, 6)
            for key, libero in ((AGENT, "obs/agentview_rgb"), (WRIST, "obs/eye_in_hand_rgb")):
                np.testing.assert_array_equal(demo[libero + "_raw"][()], src[i][key])
                changed = changed_frames(demo[libero][()], src[i][key])
                np.testing.assert_array_equal(changed, expected[i][key])  # a cue exactly where expected
            assert expected[i][AGENT].any() and expected[i][WRIST].any()


def test_lerobot_v21_openpi_sink(regenerated, tmp_path: Path) -> None:
    source, spec = regenerated
    reader = Hdf5Reader(source)
    out = tmp_path / "openpi_v21"
    writer, layout = open_sink(out, "lerobot-v21", reader.metadata, layout="openpi-libero")
    augment_dataset(reader, writer, spec, "default", keep_raw=True, layout=layout, progress=False)
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v2.1" and info["total_episodes"] == EPISODES
    assert info["total_frames"] == EPISODES * STEPS
    assert {"image", "wrist_image", "state", "actions"} <= set(info["features"])
    assert info["features"]["image"]["shape"] == [HEIGHT, WIDTH, 3]
    record = info["aimbot"]
    assert record["style"]["name"] == "default"
    # Image statistics describe the written (augmented) images, not the raw ones.
    stats = [json.loads(line)["stats"] for line in (out / "meta/episodes_stats.jsonl").read_text().splitlines()]
    assert all(st["image"]["mean"] != st["image_raw"]["mean"] for st in stats)
    expected, src = cue_expected(source, spec), source_columns(source)
    # LeRobot numbers episodes from 0 (robomimic demos from 1); a source without language gets its env name.
    tasks = [json.loads(line) for line in (out / "meta/tasks.jsonl").read_text().splitlines()]
    assert tasks == [{"task_index": 0, "task": "Lift"}]
    for i in range(1, EPISODES + 1):
        table = pq.read_table(out / f"data/chunk-000/episode_{i - 1:06d}.parquet")
        assert table.num_rows == STEPS
        assert table["episode_index"].to_pylist() == [i - 1] * STEPS
        assert table["task_index"].to_pylist() == [0] * STEPS
        assert table["index"].to_pylist() == list(range((i - 1) * STEPS, i * STEPS))
        actions = np.stack(table["actions"].to_numpy(zero_copy_only=False))
        np.testing.assert_array_equal(actions, src[i]["actions"].astype(np.float32))
        assert np.stack(table["state"].to_numpy(zero_copy_only=False)).shape == (STEPS, 8)
        for key, name in ((AGENT, "image"), (WRIST, "wrist_image")):
            raw = png_frames(table[name + "_raw"])
            np.testing.assert_array_equal(raw, src[i][key][:, ::-1, ::-1])  # openpi's 180-degree rotation
            np.testing.assert_array_equal(changed_frames(png_frames(table[name]), raw), expected[i][key])


def test_lerobot_v30_video_sink_with_depth(regenerated, augmented_v30: Path) -> None:
    source, spec = regenerated
    reader = Hdf5Reader(source)
    out = augmented_v30
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0"
    assert info["features"][AGENT]["dtype"] == "video"
    assert info["features"]["obs/agentview_depth"]["info"]["video.pix_fmt"] == "gray12le"
    rows = pq.read_table(next((out / "meta/episodes").rglob("*.parquet"))).to_pylist()
    assert [r["length"] for r in rows] == [STEPS] * EPISODES
    assert [r["episode_index"] for r in rows] == list(range(EPISODES))  # source demos 1..N
    data = pq.read_table(next((out / "data").rglob("*.parquet")))
    expected, src = cue_expected(source, spec), source_columns(source)
    spec_obj, style = load_spec(spec), aimbot.Style.preset("default")
    exact = {i: augment_columns(reader.read_episode(i), spec_obj, style, reader.metadata) for i in src}
    for row in rows:
        mine = data.filter(pa.compute.equal(data["episode_index"], row["episode_index"]))
        i = row["episode_index"] + 1  # the source demo
        np.testing.assert_array_equal(np.stack(mine["actions"].to_numpy(zero_copy_only=False)), src[i]["actions"])
        for key in (AGENT, WRIST):

            def decoded(k: str, row=row) -> np.ndarray:
                path = out / info["video_path"].format(video_key=k, chunk_index=row[f"videos/{k}/chunk_index"],
                                                       file_index=row[f"videos/{k}/file_index"])  # fmt: skip
                return video_frames(path, row[f"videos/{k}/from_timestamp"], row[f"videos/{k}/to_timestamp"])

            augmented, raw = decoded(key).astype(int), decoded(key + "_raw").astype(int)
            assert len(augmented) == len(raw) == STEPS
            # Lossy video: on the pixels the cue covers (from the exact, lossless augmentation) the
            # decoded video keeps a good part of the cue's colour change (yuv420p blurs a 2-px line).
            cue = exact[i][key].astype(int)
            base = src[i][key].astype(int)
            mask = np.any(cue != base, axis=-1)
            np.testing.assert_array_equal(mask.any(axis=(1, 2)), expected[i][key])
            change = (cue - base)[mask]
            kept = float(((augmented - base)[mask] * change).sum() / (change * change).sum())
            kept_raw = float(((raw - base)[mask] * change).sum() / (change * change).sum())
            # The raw stream carries no cue: what it "keeps" is the codec's own bias on the colours under the
            # cue (yuv420p halves the chroma): 0.12 on the wrist view, whose reticle is at its largest at
            # contact and while holding, well below `kept`.
            assert kept > 0.3 and abs(kept_raw) < 0.2, (key, kept, kept_raw)


def test_ray_engine_equals_local(regenerated, tmp_path: Path) -> None:
    pytest.importorskip("ray", reason="Ray is needed for engine='ray' (pip install aimbot[ray])")
    source, spec = regenerated
    reader = Hdf5Reader(source)
    outputs = {}
    for engine in ("local", "ray"):
        out = tmp_path / f"{engine}.hdf5"
        writer, layout = open_sink(out, "hdf5", reader.metadata)
        report = augment_dataset(reader, writer, spec, "grasp_sense", engine=engine, workers=2, progress=False)
        assert report.written == tuple(range(1, EPISODES + 1))
        with h5py.File(out) as f:
            outputs[engine] = {n: f[f"data/{n}/{AGENT}"][()] for n in f["data"]}
    assert outputs["ray"].keys() == outputs["local"].keys()
    for name in outputs["local"]:
        np.testing.assert_array_equal(outputs["ray"][name], outputs["local"][name])


def test_cli_job_killed_after_the_first_episode_resumes_to_the_same_result(regenerated, tmp_path: Path, cli) -> None:
    source, spec = regenerated
    args = ["--spec", str(spec), "--format", "lerobot-v21", "--layout", "openpi-libero", "--quiet"]
    reference = tmp_path / "uninterrupted"
    done = cli.run("augment", str(source), str(reference), *args)
    assert done.returncode == 0, done.stderr
    assert f"verified {EPISODES} episodes" in done.stdout

    out = tmp_path / "killed"
    job = cli.start("augment", str(source), str(out), *args, AIMBOT_AUGMENT_EPISODE_DELAY_S="60")
    records = out / "meta/.episodes"
    deadline = time.monotonic() + 120
    while not (records.is_dir() and any(records.glob("episode_*.json"))):
        assert job.poll() is None, job.stdout.read() if job.stdout else ""
        assert time.monotonic() < deadline, "the first episode was never finished"
        time.sleep(0.05)
    os.killpg(job.pid, signal.SIGKILL)
    job.wait(timeout=30)
    assert not (out / "meta/info.json").exists()  # killed before finalizing
    assert len(list(records.glob("episode_*.json"))) == 1
    # What a writer killed inside replaced_atomically leaves behind: removed on resume.
    stale = out / "data/chunk-000/.episode_000002.deadbeef.tmp.parquet"
    stale.write_bytes(b"half written")

    resumed = cli.run("augment", str(source), str(out), *args)
    assert resumed.returncode == 0, resumed.stderr
    assert "skipped 1 finished" in resumed.stdout
    assert not [p for p in out.rglob("*") if ".tmp" in p.name]
    files = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file() and p.parts[-2] != ".episodes")
    assert files == sorted(p.relative_to(reference) for p in reference.rglob("*")
                           if p.is_file() and p.parts[-2] != ".episodes")  # fmt: skip
    for path in files:
        if path.suffix == ".parquet":
            assert pq.read_table(out / path).equals(pq.read_table(reference / path)), path
        else:
            assert (out / path).read_bytes() == (reference / path).read_bytes(), path


@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="finds the worker processes in /proc (Linux)")
def test_cli_workers_die_with_the_cli_on_kill_9(regenerated, tmp_path: Path, cli) -> None:
    source, spec = regenerated
    out = tmp_path / "out.hdf5"
    job = cli.start("augment", str(source), str(out), "--spec", str(spec), "--format", "hdf5", "--workers", "2",
                    "--quiet", AIMBOT_AUGMENT_EPISODE_DELAY_S="60")  # fmt: skip
    with killed_at_exit(job):
        parts = out.with_name(out.name + ".parts")
        deadline = time.monotonic() + 240
        while not (parts.is_dir() and any(parts.glob("demo_*.hdf5"))):
            assert job.poll() is None, job.stdout.read() if job.stdout else ""
            assert time.monotonic() < deadline, "the first episode was never finished"
            time.sleep(0.05)
        workers = children(job.pid)  # two workers and multiprocessing's resource tracker
        assert len(workers) >= 2
        check_kill_9_ends(job, workers)


def test_task_for_sources_without_language(regenerated, tmp_path: Path) -> None:
    source, spec = regenerated
    reader = Hdf5Reader(source)
    out = tmp_path / "with_task"
    writer, layout = open_sink(out, "lerobot-v21", reader.metadata, layout="openpi-libero")
    augment_dataset(reader, writer, spec, "default", layout=layout, progress=False, limit=1, task="lift the red cube")
    tasks = [json.loads(line) for line in (out / "meta/tasks.jsonl").read_text().splitlines()]
    assert tasks == [{"task_index": 0, "task": "lift the red cube"}]
