"""The augmentation job: corrupt inputs name the episode and key and keep finished work; limit;
LeRobot sources (depth from 12-bit HEVC video); the spec is checked before any work."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from aimbot.cli import main as aimbot_main

h5py = pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")
pytest.importorskip("pyarrow", reason="pyarrow is needed for LeRobot datasets (pip install aimbot[datasets])")
pytest.importorskip("av", reason="PyAV is needed for LeRobot videos (pip install aimbot[datasets])")

from aimbot.datasets.hdf5 import Hdf5Reader  # noqa: E402
from aimbot.datasets.job import (  # noqa: E402
    DELAY_ENV,
    AugmentError,
    augment_dataset,
    changed_fraction,
    job_manifest_path,
    open_sink,
    style_metadata,
)
from aimbot.datasets.lerobot import LeRobotReader  # noqa: E402
from aimbot.datasets.spec import SpecError, parse_spec  # noqa: E402
from aimbot.errors import InputError  # noqa: E402

from .conftest import EPISODES, STEPS  # noqa: E402


def hdf5_job(source: Path, spec: Path, out: Path, **kwargs):
    reader = Hdf5Reader(source)
    writer, layout = open_sink(out, "hdf5", reader.metadata)
    return writer, augment_dataset(reader, writer, spec, "default", layout=layout, progress=False, **kwargs)


def test_missing_key_names_episode_and_key_and_keeps_written_episodes(regenerated, regenerated_copy, tmp_path) -> None:
    source, spec = regenerated_copy
    with h5py.File(source, "r+") as f:
        del f["data/demo_2/obs/agentview_depth"]
    out = tmp_path / "out.hdf5"
    with pytest.raises(AugmentError, match=r"episode 2.*'obs/agentview_depth'.*missing") as info:
        hdf5_job(source, spec, out)
    assert "episodes [1] are written and kept" in str(info.value)
    reader = Hdf5Reader(source)
    writer, _ = open_sink(out, "hdf5", reader.metadata)
    assert writer.finished_episodes() == {1}
    assert not out.exists()  # not finalized: an incomplete output never looks finished
    # The input is fixed: the re-run keeps episode 1 and does the rest.
    _, report = hdf5_job(regenerated[0], spec, out)
    assert report.skipped == (1,) and report.written == (2, 3)
    assert report.verified.episodes == EPISODES
    assert report.cpu_s > 0 and report.verify_cpu_s > 0  # what bench_ray_job.py adds up


def test_mismatched_lengths_name_the_key(regenerated_copy, tmp_path) -> None:
    source, spec = regenerated_copy
    with h5py.File(source, "r+") as f:
        demo = f["data/demo_3"]
        pos = demo["obs/robot0_eef_pos"][()]
        del demo["obs/robot0_eef_pos"]
        demo["obs/robot0_eef_pos"] = pos[:30]
    with pytest.raises(AugmentError, match=r"episode 3.*'obs/robot0_eef_pos'.*30 frames"):
        hdf5_job(source, spec, tmp_path / "out.hdf5", workers=2)


def test_truncated_episode_names_num_samples(regenerated_copy, tmp_path) -> None:
    source, spec = regenerated_copy
    with h5py.File(source, "r+") as f:
        demo = f["data/demo_1"]
        for key in list(demo.keys()):
            if isinstance(demo[key], h5py.Dataset):
                value = demo[key][()]
                del demo[key]
                demo[key] = value[:-5]
        obs = demo["obs"]
        for key in list(obs.keys()):
            value = obs[key][()]
            del obs[key]
            obs[key] = value[:-5]
    with pytest.raises(AugmentError, match=r"episode 1.*num_samples"):
        hdf5_job(source, spec, tmp_path / "out.hdf5")


def test_spec_that_does_not_fit_fails_before_any_work(regenerated, tmp_path) -> None:
    source, spec = regenerated
    bad = tmp_path / "bad.toml"
    bad.write_text(spec.read_text().replace("obs/agentview_K", "obs/no_such_K"))
    out = tmp_path / "out.hdf5"
    with pytest.raises(SpecError, match="no_such_K"):
        hdf5_job(source, bad, out)
    assert not out.exists() and not out.with_name(out.name + ".parts").exists()


def test_cli_reports_errors_with_exit_code_2(regenerated, tmp_path, cli) -> None:
    source, spec = regenerated
    bad = tmp_path / "bad.toml"
    bad.write_text(spec.read_text().replace('"obs/robot0_eef_pos"', '"obs/eef_position"'))
    done = cli.run("augment", str(source), str(tmp_path / "out"), "--spec", str(bad), "--quiet")
    assert done.returncode == 2
    assert "end_effector.position: key 'obs/eef_position' not found" in done.stderr


def test_limit_is_a_verified_dry_run_and_metadata_records_the_style(regenerated, tmp_path) -> None:
    import aimbot

    source, spec = regenerated
    out = tmp_path / "dry.hdf5"
    _, report = hdf5_job(source, spec, out, limit=1)
    assert report.written == (1,) and report.verified.episodes == 1 and report.frames == STEPS
    with h5py.File(out) as f:
        assert sorted(f["data"]) == ["demo_1"]
        record = json.loads(f["data"].attrs["aimbot"])
    assert record["style"] == json.loads(json.dumps(style_metadata(aimbot.Style.preset("default"))))
    assert record["cameras"]["robot0_eye_in_hand"]["kind"] == "wrist" and record["keep_raw"] is False
    # the HDF5 output is drawable too: the spec of its own columns, RGB with cues (no keep_raw)
    drawable = record["drawable"]
    assert drawable["rgb_has_cues"] is True
    assert parse_spec(drawable["spec"]).cameras["robot0_eye_in_hand"].rgb == "obs/robot0_eye_in_hand_image"


def test_resuming_with_another_style_is_refused(regenerated, tmp_path) -> None:
    source, spec = regenerated
    out = tmp_path / "out.hdf5"
    reader = Hdf5Reader(source)
    writer, layout = open_sink(out, "hdf5", reader.metadata)
    augment_dataset(reader, writer, spec, "default", layout=layout, progress=False, limit=1)
    with pytest.raises(AugmentError, match=r"^destination: .*other settings \(style 'default' then, 'bullseye' now\)"
                       r".*; write to a new output") as refused:  # fmt: skip
        augment_dataset(reader, writer, spec, "bullseye", layout=layout, progress=False)
    assert "parameters" not in str(refused.value) and len(str(refused.value)) < 400  # names, not the style dict
    report = augment_dataset(reader, writer, spec, "default", layout=layout, progress=False)
    assert report.skipped == (1,) and report.written == (2, 3)


def test_unknown_sink_names_the_argument(regenerated) -> None:
    reader = Hdf5Reader(regenerated[0])
    with pytest.raises(InputError, match="format"):
        open_sink("x", "tfrecord", reader.metadata)
    with pytest.raises(InputError, match="layout"):
        open_sink("x", "libero-hdf5", reader.metadata, layout="openpi-libero")


@pytest.fixture(scope="module")
def lerobot_source(regenerated, tmp_path_factory) -> Path:
    """The regenerated demos as a LeRobot v2.1 dataset: RGB in mp4, depth in 12-bit HEVC, cameras in columns."""
    from aimbot.datasets.episode import Episode

    source, _ = regenerated
    reader = Hdf5Reader(source)
    root = tmp_path_factory.mktemp("lerobot") / "lift_v21"
    writer, _ = open_sink(root, "lerobot-v21", reader.metadata, layout="same")  # a source with the regenerated names
    for position, index in enumerate(reader.episode_indices()):  # LeRobot numbers episodes from 0
        episode = reader.read_episode(index)
        writer.write_episode(Episode(position, episode.columns, task="lift the cube"))
    writer.finalize({})
    return root


def test_lerobot_source_with_depth_video(lerobot_source, regenerated, tmp_path) -> None:
    _, spec = regenerated
    reader = LeRobotReader(lerobot_source)
    out = tmp_path / "from_lerobot"
    writer, layout = open_sink(out, "lerobot-v30", reader.metadata, spec=spec)
    report = augment_dataset(reader, writer, spec, "default", layout=layout, progress=False)
    assert report.written == tuple(range(EPISODES)) and report.verified.decoded_videos > 0
    assert report.changed_pixels["agentview"] > 0 and report.changed_pixels["robot0_eye_in_hand"] > 0
    info = json.loads((out / "meta/info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["total_frames"] == EPISODES * STEPS


def test_undecodable_video_names_episode_and_key(lerobot_source, regenerated, tmp_path) -> None:
    _, spec = regenerated
    broken = tmp_path / "broken"
    shutil.copytree(lerobot_source, broken)
    video = broken / "videos/chunk-000/obs/agentview_image/episode_000001.mp4"  # the second of episodes 0..2
    assert video.is_file()
    video.write_bytes(video.read_bytes()[:200])  # cut off after the header
    reader = LeRobotReader(broken)
    out = tmp_path / "out"
    writer, layout = open_sink(out, "lerobot-v21", reader.metadata, spec=spec)
    with pytest.raises(AugmentError, match=r"episode 1.*obs/agentview_image"):
        augment_dataset(reader, writer, spec, "default", layout=layout, progress=False)
    assert writer.finished_episodes() == {0}
    assert (out / "data/chunk-000/episode_000000.parquet").is_file()


def test_changed_pixels_are_reported_per_camera(regenerated, tmp_path) -> None:
    _, report = hdf5_job(*regenerated, tmp_path / "o.hdf5", verify=False)
    assert report.verified is None
    assert 0 < report.changed_pixels["agentview"] < 0.2
    assert 0 < report.changed_pixels["robot0_eye_in_hand"] < 0.2
    assert 0 < report.aimbot_share < 1 and np.isfinite(report.frames_per_s)


def test_changed_fraction_counts_a_pixel_once_whichever_channels_differ() -> None:
    rng = np.random.default_rng(3)
    raw = rng.integers(0, 256, (4, 16, 24, 3), dtype=np.uint8)
    augmented = raw.copy()
    augmented[0, 1, 2, 0] ^= 1  # one channel
    augmented[1, 3, 4, :] ^= 7  # all three channels of one pixel
    augmented[3, 5, 6, 1:] ^= 255  # two channels
    assert changed_fraction(augmented, raw) == 3 / (4 * 16 * 24)
    assert changed_fraction(augmented, raw) == float(np.any(augmented != raw, axis=-1).mean())
    assert changed_fraction(raw, raw.copy()) == 0.0
    assert changed_fraction(raw[:0], raw[:0]) == 0.0
    for seed in range(20):  # random pixels and channels, several per row, some rows untouched
        rng = np.random.default_rng(seed)
        noisy = raw.copy()
        hit = rng.random(raw.shape) < rng.choice([0.001, 0.02, 0.3])
        noisy[hit] ^= rng.integers(1, 256, raw.shape, dtype=np.uint8)[hit]
        assert changed_fraction(noisy, raw) == float(np.any(noisy != raw, axis=-1).mean())


def test_a_second_job_on_the_same_output_is_refused_and_touches_nothing(regenerated, tmp_path) -> None:
    import os

    from aimbot.datasets.job import job_lock_path, job_manifest_path
    from aimbot.datasets.lock import OutputLockedError, output_lock

    source, spec = regenerated
    out = tmp_path / "out.hdf5"
    writer, _ = open_sink(out, "hdf5", Hdf5Reader(source).metadata)
    in_flight = writer.parts / ".demo_1.0123abcd.tmp.hdf5"  # the first job is writing it right now
    in_flight.parent.mkdir()
    in_flight.write_bytes(b"partial")
    with output_lock(job_lock_path(writer)):
        with pytest.raises(OutputLockedError, match=rf"another job is writing this output.*pid {os.getpid()}"):
            hdf5_job(source, spec, out)
        assert in_flight.is_file() and not job_manifest_path(writer).exists()
    _, report = hdf5_job(source, spec, out)  # released: the next job runs and removes the stale file
    assert report.written == (1, 2, 3) and not in_flight.exists() and not job_lock_path(writer).exists()


def test_files_of_an_unfinished_episode_are_removed(regenerated, tmp_path) -> None:
    from aimbot.datasets.episode import Episode
    from aimbot.datasets.job import remove_stale_temporaries
    from aimbot.datasets.lerobot import LeRobotFormat, LeRobotWriter

    source, _ = regenerated
    read = Hdf5Reader(source).read_episode(1)
    episode = Episode(read.index, read.columns, task="lift the cube")  # a LeRobot episode needs its task
    for version in ("v2.1", "v3.0"):
        writer = LeRobotWriter(tmp_path / version, LeRobotFormat(version=version))
        writer.write_episode(episode)  # finished: has its record
        killed = writer.root / ("videos/chunk-000/obs/agentview_image/episode_000002.mp4" if version == "v2.1"
                                else ".staging/episode_000002/obs/agentview_image.mp4")  # fmt: skip
        killed.parent.mkdir(parents=True, exist_ok=True)
        killed.write_bytes(b"a killed task's final-named file, no record")
        kept = set(writer.root.rglob("*")) - {killed}
        removed = remove_stale_temporaries(writer)
        assert killed in removed and not killed.exists(), version
        assert all(p.exists() for p in kept if p.is_file()) and writer.finished_episodes() == {1}


BAD_AUGMENT_ARGUMENTS = [
    (["--format", "hdf5"], "x6", "destination", "no .hdf5 suffix"),
    (["--format", "libero-hdf5"], "x6.hdf5", "destination", "one <task>_demo.hdf5 per task"),
    (["--format", "lerobot-v30"], "out.hdf5", "destination", "this format writes a directory"),
    (["--workers", "0"], "out", "workers", "integer >= 1, got 0"),
    (["--workers", "-3"], "out", "workers", "integer >= 1, got -3"),
    (["--limit", "0"], "out", "limit", "integer >= 1, got 0"),
    (["--ray-address", "auto"], "out", "ray_address", "engine is 'local'"),
    (["--format", "hdf5", "--images", "video"], "out.hdf5", "images", "LeRobot formats"),
    (["--style", "no_such_style"], "out", "style", "'no_such_style'"),
    (["--format", "hdf5"], "a_file/out.hdf5", "destination", "which is a file, not a folder"),
    (["--format", "hdf5"], "x" * 300 + ".hdf5", "destination", "is 305 bytes long"),
]


@pytest.mark.parametrize(("extra", "destination", "argument", "problem"), BAD_AUGMENT_ARGUMENTS)
def test_augment_checks_every_argument_before_any_work(
    regenerated, tmp_path, capsys, extra, destination, argument, problem
) -> None:
    source, spec = regenerated
    (tmp_path / "a_file").write_text("not a folder")
    before = sorted(tmp_path.rglob("*"))
    out = tmp_path / destination
    code = aimbot_main(["augment", str(source), str(out), "--spec", str(spec), "--quiet", *extra])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith(f"aimbot augment: error: {argument}: ") and problem in err, err
    assert "; " in err and err.count("\n") == 1  # problem; fix - on one line
    assert sorted(tmp_path.rglob("*")) == before  # nothing written, no job record


def test_a_rejected_run_leaves_no_record_that_blocks_the_corrected_one(regenerated, tmp_path, cli) -> None:
    source, spec = regenerated
    out = tmp_path / "out"
    args = ["augment", str(source), str(out), "--spec", str(spec), "--quiet", "--limit", "1", "--no-verify"]
    rejected = cli.run(*args, "--workers", "0")
    assert rejected.returncode == 2 and "Traceback" not in rejected.stderr
    assert rejected.stderr.startswith("aimbot augment: error: workers: ")
    assert not out.exists()
    corrected = cli.run(*args, "--style", "bullseye")  # another style than the rejected run's default
    assert corrected.returncode == 0, corrected.stderr


def test_a_run_that_wrote_nothing_leaves_nothing(regenerated, regenerated_copy, tmp_path) -> None:
    source, spec = regenerated_copy
    with h5py.File(source, "r+") as f:
        f["data/demo_1"].attrs["num_samples"] = STEPS + 5  # the first episode fails: no episode is written
    out = tmp_path / "out"
    writer, layout = open_sink(out, "lerobot-v21", Hdf5Reader(source).metadata, spec=spec)
    with pytest.raises(AugmentError, match=r"(?s)episode 1.*num_samples.*\(no episode was written, nothing is kept"):
        augment_dataset(Hdf5Reader(source), writer, spec, "default", layout=layout, progress=False, limit=1)
    assert not out.exists() and not job_manifest_path(writer).exists()
    # so the next run may use other settings: nothing was started
    report = augment_dataset(Hdf5Reader(regenerated[0]), writer, spec, "bullseye", layout=layout,
                             progress=False, limit=1, verify=False)  # fmt: skip
    assert report.written == (1,)


def test_failure_with_two_workers_lists_every_written_episode(regenerated_copy, tmp_path, monkeypatch) -> None:
    """Episodes running beside the failed one are written while the pool shuts down; the message
    names what is on disk (it said ``episodes []`` while 1 and 3 were written)."""
    source, spec = regenerated_copy
    with h5py.File(source, "r+") as f:
        del f["data/demo_2/obs/agentview_depth"]
    monkeypatch.setenv(DELAY_ENV, "3")  # the good episodes report after the failure (spawned workers inherit it)
    out = tmp_path / "out.hdf5"
    with pytest.raises(AugmentError, match=r"episode 2.*missing") as info:
        hdf5_job(source, spec, out, workers=2)
    reader = Hdf5Reader(source)
    written = open_sink(out, "hdf5", reader.metadata)[0].finished_episodes()
    assert 1 in written and 2 not in written
    assert f"episodes {sorted(written)} are written and kept" in str(info.value)


def test_frames_without_a_cue_are_counted_per_camera(regenerated, regenerated_copy, tmp_path, capsys) -> None:
    """Frames whose end-effector is out of view are written unchanged and counted, per camera, not passed over."""
    source, spec = regenerated_copy
    _, before = hdf5_job(regenerated[0], spec, tmp_path / "before.hdf5", verify=False)
    with h5py.File(source, "r+") as f:
        position = f["data/demo_2/obs/robot0_eef_pos"]
        moved = position[()]
        moved[:5] += [10.0, 0.0, 0.0]  # ten metres away: behind or beside every camera
        position[...] = moved
    argv = ["augment", str(source), str(tmp_path / "after.hdf5"), "--spec", str(spec), "--format", "hdf5",
            "--quiet", "--no-verify"]  # fmt: skip
    assert aimbot_main(argv) == 0
    err = capsys.readouterr().err
    warning = [line for line in err.splitlines() if line.startswith("aimbot augment: warning: no cue drawn on ")]
    assert len(warning) == 1, err
    for camera, count in before.undrawn_frames.items():
        assert f"{camera} {count + 5} of {EPISODES * STEPS} frames" in warning[0], (warning, before.undrawn_frames)


def test_an_unrelated_destination_is_refused_unless_allowed(regenerated, tmp_path) -> None:
    """A folder or file no augment of this output started is someone else's: refused before any write."""
    source, spec = regenerated
    reader = Hdf5Reader(source)
    folder = tmp_path / "someone_elses"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    writer, layout = open_sink(folder, "lerobot-v21", reader.metadata, spec=spec)
    with pytest.raises(InputError, match=r"destination: .*someone_elses is a folder that already holds files.*"
                       r"pass --allow-nonempty"):  # fmt: skip
        augment_dataset(reader, writer, spec, "default", layout=layout, progress=False, limit=1)
    assert [p.name for p in folder.iterdir()] == ["notes.txt"]  # nothing written, no lock left
    report = augment_dataset(reader, writer, spec, "default", layout=layout, progress=False, limit=1,
                             allow_nonempty=True)  # fmt: skip
    assert report.written == (1,) and (folder / "notes.txt").read_text() == "mine"
    # Now it is this job's output (its manifest is there): the same run resumes without the flag.
    again = augment_dataset(reader, writer, spec, "default", layout=layout, progress=False, limit=1)
    assert again.written == () and again.skipped == (1,)
    other = tmp_path / "other.hdf5"
    shutil.copy(source, other)  # an HDF5 file with demos that would count as finished and be merged in
    writer, layout = open_sink(other, "hdf5", reader.metadata)
    for allow in (False, True):
        with pytest.raises(InputError, match=r"other.hdf5 already exists and no aimbot augment of this output"):
            augment_dataset(reader, writer, spec, "default", layout=layout, progress=False, allow_nonempty=allow)


def test_a_killed_run_that_left_only_its_lock_resumes(regenerated, tmp_path) -> None:
    """Killed right after taking the lock (no manifest yet): the folder is this job's, not someone else's."""
    source, spec = regenerated
    reader = Hdf5Reader(source)
    out = tmp_path / "out"
    writer, layout = open_sink(out, "lerobot-v21", reader.metadata, spec=spec)
    lock = job_manifest_path(writer).with_suffix(".lock")
    lock.parent.mkdir(parents=True)
    lock.write_text(json.dumps({"host": "elsewhere", "pid": 1, "started": 0.0, "token": "dead"}))
    os.utime(lock, (0, 0))  # untouched for decades: stale
    report = augment_dataset(reader, writer, spec, "default", layout=layout, progress=False, limit=1)
    assert report.written == (1,)


def test_augmenting_images_that_already_carry_cues_is_refused(regenerated, tmp_path, cli) -> None:
    source, spec = regenerated
    first = tmp_path / "first.hdf5"
    hdf5_job(source, spec, first, limit=1, keep_raw=True)
    reader = Hdf5Reader(first)
    assert reader.metadata["aimbot"]["cue_columns"] == ["obs/agentview_image", "obs/robot0_eye_in_hand_image"]
    writer, layout = open_sink(tmp_path / "second.hdf5", "hdf5", reader.metadata)
    with pytest.raises(InputError, match=r"source: camera agentview's column 'obs/agentview_image' already carries "
                       r"AimBot cues.*'obs/agentview_image_raw'"):  # fmt: skip
        augment_dataset(reader, writer, spec, "default", layout=layout, progress=False)
    # Its unaugmented copies (the spec the output records of its own columns) may be drawn on again.
    own = parse_spec(reader.metadata["aimbot"]["drawable"]["spec"])
    report = augment_dataset(reader, writer, own, "bullseye", layout=layout, progress=False)
    assert report.written == (1,)
    done = cli.run("augment", str(first), str(tmp_path / "third"), "--spec", str(spec), "--quiet")
    assert done.returncode == 2 and done.stderr.count("\n") == 1
    assert done.stderr.startswith("aimbot augment: error: source: camera agentview's column 'obs/agentview_image'")
    assert not (tmp_path / "third").exists()


def test_the_same_job_from_two_folders_writes_the_same_bytes(regenerated, tmp_path, cli) -> None:
    """Every file of the output, info.json and the lossless depth videos included, is the same whether
    the job runs from the spec's folder or from another with other relative paths."""
    import subprocess
    import sys

    source, spec = regenerated
    outputs = []
    for name, cwd in (("one", spec.parent), ("two", tmp_path)):
        out = tmp_path / name / "v30"
        relative_spec = spec.name if cwd == spec.parent else str(spec)
        done = subprocess.run([sys.executable, "-m", "aimbot.cli", "augment", str(source), str(out), "--spec",
                               relative_spec, "--format", "lerobot-v30", "--limit", "2", "--quiet"],
                              cwd=cwd, env=cli.env(), capture_output=True, text=True, timeout=600)  # fmt: skip
        assert done.returncode == 0, done.stderr
        outputs.append({str(p.relative_to(out)): p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()})
    assert sorted(outputs[0]) == sorted(outputs[1])
    assert any(name.endswith(".mp4") and "depth" in name for name in outputs[0])
    differ = [name for name in outputs[0] if outputs[0][name] != outputs[1][name]]
    assert differ == []
    assert LeRobotReader(tmp_path / "one" / "v30").metadata["aimbot"]["spec"] == str(spec.resolve())
