"""The final verification fails loudly on tampered outputs, naming the episode and key."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

h5py = pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")
pq = pytest.importorskip(
    "pyarrow.parquet", reason="pyarrow is needed for LeRobot datasets (pip install aimbot[datasets])"
)
pytest.importorskip("av", reason="PyAV is needed for LeRobot videos (pip install aimbot[datasets])")

from aimbot.datasets import job  # noqa: E402
from aimbot.datasets.hdf5 import Hdf5Reader  # noqa: E402
from aimbot.datasets.job import augment_dataset, expected_episodes, open_sink, output_numbering  # noqa: E402
from aimbot.datasets.spec import load_spec  # noqa: E402
from aimbot.datasets.verify import VerificationError, decode_video, read_output, verify_dataset  # noqa: E402


def check(output: Path, source: Path, spec: Path, layout, keep_raw: bool = False):
    reader = Hdf5Reader(source)
    changed: dict[int, set[str]] = {}
    indices = reader.episode_indices()
    # As the job numbers them: LeRobot outputs from 0, HDF5 outputs keep the source's demo numbers.
    numbering = output_numbering(indices) if output.suffix != ".hdf5" else None

    def expected():
        for index, columns, keys in expected_episodes(reader, load_spec(spec), indices, keep_raw, layout, numbering):
            changed[index] = keys
            yield index, columns

    return verify_dataset(output, expected(), changed)


@pytest.fixture(scope="module")
def written(regenerated, tmp_path_factory):
    """Augmented outputs to tamper with: robomimic HDF5, LeRobot v2.1 and v3.0 with mp4 videos."""
    source, spec = regenerated
    reader = Hdf5Reader(source)
    outputs = {}
    for name, fmt in (("out.hdf5", "hdf5"), ("v21", "lerobot-v21"), ("v30", "lerobot-v30")):
        out = tmp_path_factory.mktemp("written") / name
        writer, layout = open_sink(out, fmt, reader.metadata, spec=spec)  # LeRobot sinks: LeRobot's names
        augment_dataset(reader, writer, spec, "default", layout=layout, progress=False)
        outputs[fmt] = (out, layout)
    return outputs


def test_untampered_outputs_pass(written, regenerated) -> None:
    out, layout = written["hdf5"]
    report = check(out, *regenerated, layout)
    assert report.episodes == 3 and report.frames == 120 and report.exact_columns > 60
    out, layout = written["lerobot-v21"]
    report = check(out, *regenerated, layout)
    assert report.decoded_videos == 3 * 4  # two RGB and two depth videos per episode


def test_changed_untouched_column_is_named(written, regenerated, tmp_path) -> None:
    out, layout = written["hdf5"]
    copy = tmp_path / out.name
    shutil.copy(out, copy)
    with h5py.File(copy, "r+") as f:
        f["data/demo_2/actions"][3, 0] += 1e-6
    with pytest.raises(VerificationError, match=r"episode 2, key 'actions': differs from the source"):
        check(copy, *regenerated, layout)


def test_missing_episode_and_frames_are_named(written, regenerated, tmp_path) -> None:
    out, layout = written["hdf5"]
    copy = tmp_path / out.name
    shutil.copy(out, copy)
    with h5py.File(copy, "r+") as f:
        del f["data/demo_3"]
        states = f["data/demo_1/states"][()]
        del f["data/demo_1/states"]
        f["data/demo_1/states"] = states[:-1]
    with pytest.raises(VerificationError) as info:
        check(copy, *regenerated, layout)
    message = str(info.value)
    assert "episode 3: missing in the output" in message
    assert "episode 1, key 'states': 39 frames" in message


def test_undecodable_or_short_video_is_named(written, regenerated, tmp_path) -> None:
    out, layout = written["lerobot-v21"]
    copy = tmp_path / "v21"
    shutil.copytree(out, copy)
    video = copy / "videos/chunk-000/observation.images.agentview/episode_000001.mp4"
    video.write_bytes(b"not an mp4 at all")
    with pytest.raises(VerificationError, match=r"episode_000001.mp4.*cannot be decoded"):
        check(copy, *regenerated, layout)
    shutil.copy(
        out / "videos/chunk-000/observation.images.agentview/episode_000000.mp4", video
    )  # 40 frames of the wrong episode
    table = pq.read_table(copy / "data/chunk-000/episode_000002.parquet")
    pq.write_table(table.slice(0, 35), copy / "data/chunk-000/episode_000002.parquet")
    with pytest.raises(VerificationError) as info:
        check(copy, *regenerated, layout)
    assert "episode 2, key 'action': 35 frames" in str(info.value)


def test_independent_reader_matches_the_files(written) -> None:
    out, _ = written["lerobot-v21"]
    episodes = dict(read_output(out))
    assert sorted(episodes) == [0, 1, 2]  # LeRobot numbers the source's demos 1..3 from 0
    agent = episodes[0]["observation.images.agentview"]
    assert agent.values.shape == (40, 80, 64, 3) and not agent.lossless
    depth = decode_video(out / "videos/chunk-000/observation.images.agentview_depth/episode_000000.mp4")
    assert depth.shape == (40, 80, 64) and depth.dtype == np.uint16 and depth.max() < 4096


def test_v30_read_back_decodes_each_video_file_once(regenerated, tmp_path, monkeypatch) -> None:
    import av

    source, spec = regenerated
    reader = Hdf5Reader(source)
    out = tmp_path / "v30"
    writer, layout = open_sink(out, "lerobot-v30", reader.metadata, spec=spec)
    augment_dataset(reader, writer, spec, "default", layout=layout, progress=False, verify=False)
    video_files = sorted((out / "videos").rglob("*.mp4"))
    assert len(video_files) == 4  # 4 video keys, 3 episodes each in one file
    opened: list[str] = []
    real_open = av.open
    monkeypatch.setattr(av, "open", lambda path, *a, **k: opened.append(str(path)) or real_open(path, *a, **k))
    episodes = dict(read_output(out))
    assert sorted(opened) == sorted(map(str, video_files))  # each file once, not once per episode
    assert sorted(episodes) == [0, 1, 2]
    monkeypatch.setattr(av, "open", real_open)
    rows = {r["episode_index"]: r for r in pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()}
    for index, columns in episodes.items():  # the same frames as decoding each episode's range on its own
        for path in video_files:
            key = str(path.parent.parent.relative_to(out / "videos"))
            row = rows[index]
            alone = decode_video(path, row[f"videos/{key}/from_timestamp"], row[f"videos/{key}/to_timestamp"])
            np.testing.assert_array_equal(columns[key].values, alone)
    report = check(out, source, spec, layout)
    assert report.episodes == 3 and report.decoded_videos == 3 * 4


class MeetInWorkers:
    """Stands in for ``job.verify_episodes`` in the workers (picklable): each task records its worker's
    pid, waits until tasks in ``workers`` different processes have started (at most ``timeout_s``:
    tasks run one after the other never meet), then runs the real check."""

    def __init__(self, folder: Path, workers: int = 2, timeout_s: float = 120.0) -> None:
        self.folder, self.workers, self.timeout_s = folder, workers, timeout_s

    def __call__(self, task):
        import os
        import time

        from aimbot.datasets.job import verify_episodes

        (self.folder / str(os.getpid())).touch()
        deadline = time.monotonic() + self.timeout_s
        while len(list(self.folder.iterdir())) < self.workers and time.monotonic() < deadline:
            time.sleep(0.05)
        return verify_episodes(task)


def verify_in_parallel(output: Path, source: Path, spec: Path, layout, workers: int = 2):
    reader = Hdf5Reader(source)
    indices = reader.episode_indices()
    numbering = output_numbering(indices) if output.suffix != ".hdf5" else {i: i for i in indices}
    return job.verify_output(reader, load_spec(spec), output, indices, numbering, False, layout,
                             engine="local", workers=workers)  # fmt: skip


@pytest.mark.parametrize("fmt", ["hdf5", "lerobot-v21", "lerobot-v30"])
def test_verification_runs_in_parallel_worker_processes_with_the_serial_result(
    written, regenerated, tmp_path, monkeypatch, fmt
) -> None:
    import os

    out, layout = written[fmt]
    met = tmp_path / "pids"
    met.mkdir()
    monkeypatch.setattr(job, "verify_episodes", MeetInWorkers(met))
    parallel = verify_in_parallel(out, *regenerated, layout)
    pids = {int(p.name) for p in met.iterdir()}
    assert len(pids) == 2 and os.getpid() not in pids  # two spawned workers checked episodes at the same time
    assert parallel == check(out, *regenerated, layout)  # episodes, frames, exact columns, decoded videos


def test_parallel_verification_of_a_v30_file_reads_each_episode_from_its_own_keyframe(written, regenerated) -> None:
    out, layout = written["lerobot-v30"]
    rows = {r["episode_index"]: r for r in pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()}
    later = dict(read_output(out, episodes=[1, 2]))  # what the second and third of three tasks read
    whole = dict(read_output(out))
    assert sorted(later) == [1, 2] and rows[1]["videos/observation.images.agentview/from_timestamp"] > 0
    for index in (1, 2):
        for key, column in whole[index].items():
            np.testing.assert_array_equal(later[index][key].values, column.values)


@pytest.mark.parametrize("fmt", ["lerobot-v21", "lerobot-v30"])
def test_parallel_verification_names_a_corrupted_video_as_the_serial_one_does(
    written, regenerated, tmp_path, fmt
) -> None:
    out, layout = written[fmt]
    copy = tmp_path / out.name
    shutil.copytree(out, copy)
    video = sorted((copy / "videos").rglob("*.mp4"))[0]
    data = bytearray(video.read_bytes())
    video.write_bytes(bytes(data[: len(data) // 3]))  # cut short: the moov atom (at the end) is gone
    with pytest.raises(VerificationError) as serial:
        check(copy, *regenerated, layout)
    with pytest.raises(VerificationError) as parallel:
        verify_in_parallel(copy, *regenerated, layout)
    assert f"{video}: video cannot be decoded" in str(serial.value)
    assert str(parallel.value) == str(serial.value)


def test_verification_on_ray_runs_its_tasks_in_parallel_ray_workers(
    written, regenerated, tmp_path, monkeypatch
) -> None:
    import os
    import sys

    pytest.importorskip("ray", reason="Ray is needed for engine='ray' (pip install aimbot[ray])")
    from ray import cloudpickle

    from aimbot.datasets.engines import engine_session

    out, layout = written["lerobot-v30"]
    met = tmp_path / "pids"
    met.mkdir()
    monkeypatch.setattr(job, "verify_episodes", MeetInWorkers(met))
    module = sys.modules[MeetInWorkers.__module__]
    cloudpickle.register_pickle_by_value(module)  # sent by value: workers need not import this test module
    try:
        reader = Hdf5Reader(regenerated[0])
        indices = reader.episode_indices()
        with engine_session("ray", 2):
            parallel = job.verify_output(reader, load_spec(regenerated[1]), out, indices, output_numbering(indices),
                                         False, layout, engine="ray", workers=2)  # fmt: skip
    finally:
        cloudpickle.unregister_pickle_by_value(module)
    pids = {int(p.name) for p in met.iterdir()}
    assert len(pids) == 2 and os.getpid() not in pids  # two Ray workers checked episodes at the same time
    assert parallel == check(out, *regenerated, layout)
