"""Frames/s of the whole dataset pipeline beside a plain decode + re-encode, and 1 -> 2 workers.

Builds a source in a temporary folder (scripted robosuite Lift demos, regenerated from their states
with RGB + depth + cameras, then repeated ``--repeat`` times to make the run long enough), then
measures on the same machine, in one run:

1. baseline: read every episode and write it to the sink with the *same* writer and codec settings,
   without AimBot (a plain decode + re-encode);
2. the AimBot job (``augment_dataset``, 1 worker, verification off): frames/s, and AimBot's share
   of the time (time in the core / time of the tasks; and, independently, 1 - baseline / job);
3. the job with 2 workers: the speed-up over 1 worker;
4. the final verification alone (independent re-read of the output).

Usage: ``python benchmarks/bench_dataset_pipeline.py [--size 128] [--episodes 3] [--repeat 4]
[--format lerobot-v21] [--layout same] [--trials 2]``. Needs robosuite + MUJOCO_GL (osmesa/egl) to make the
source, h5py, pyarrow and PyAV.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path


def make_source(folder: Path, size: int, episodes: int, steps: int, repeat: int) -> tuple[Path, Path]:
    """Record, regenerate and repeat the demos; returns ``(hdf5, spec)``."""
    from aimbot.datasets.regenerate import RegenerateConfig, record_scripted_lift, regenerate_dataset, spec_path_for

    recorded = record_scripted_lift(folder / "recorded", episodes=episodes, steps=steps)
    regenerated = folder / "regenerated.hdf5"
    config = RegenerateConfig(("agentview", "robot0_eye_in_hand"), size, size, "states")
    start = time.perf_counter()
    regenerate_dataset(recorded, regenerated, config, workers=2, progress=False)
    seconds = time.perf_counter() - start
    print(f"regenerated {episodes} demos x {steps} frames at {size}x{size}, 2 cameras: {seconds:.1f} s")
    source = folder / "source.hdf5"
    repeat_demos(regenerated, source, repeat)
    spec = source.with_name(source.stem + ".aimbot.toml")
    shutil.copy(spec_path_for(regenerated), spec)
    return source, spec


def repeat_demos(source: Path, out: Path, repeat: int) -> None:
    """Write the demos of the HDF5 ``source`` ``repeat`` times into ``out`` (renumbered, same attributes)."""
    import h5py

    with h5py.File(source) as src, h5py.File(out, "w") as dst:
        data = dst.create_group("data")
        for key, value in src["data"].attrs.items():
            data.attrs[key] = value
        names = sorted(src["data"])
        for r in range(repeat):
            for j, name in enumerate(names):
                src.copy(src["data"][name], data, name=f"demo_{r * len(names) + j}")


def plain_copy(source: Path, out: Path, sink: str, layout_name: str) -> tuple[int, float]:
    """Decode every episode and re-encode it with the job's writer, without AimBot; (frames, seconds)."""
    from aimbot.datasets.hdf5 import Hdf5Reader
    from aimbot.datasets.job import open_sink, output_columns
    from aimbot.datasets.spec import load_spec

    reader = Hdf5Reader(source)
    spec = load_spec(source.with_name(source.stem + ".aimbot.toml"))
    writer, layout = open_sink(out, sink, reader.metadata, layout=layout_name)
    frames = 0
    start = time.perf_counter()
    for index in reader.episode_indices():
        episode = reader.read_episode(index)
        writer.write_episode(layout(output_columns(episode, spec, None, keep_raw=False)))
        frames += episode.length
    writer.finalize({})
    return frames, time.perf_counter() - start


def job(source: Path, spec: Path, out: Path, sink: str, layout_name: str, workers: int, verify: bool = False):
    from aimbot.datasets.hdf5 import Hdf5Reader
    from aimbot.datasets.job import augment_dataset, open_sink

    reader = Hdf5Reader(source)
    writer, layout = open_sink(out, sink, reader.metadata, layout=layout_name)
    start = time.perf_counter()
    report = augment_dataset(reader, writer, spec, "default", workers=workers, layout=layout, progress=False,
                             verify=verify)  # fmt: skip
    return report, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=128, help="square render size (the paper: 256)")
    parser.add_argument("--episodes", type=int, default=3, help="demos to record and regenerate")
    parser.add_argument("--steps", type=int, default=40, help="steps per demo")
    parser.add_argument("--repeat", type=int, default=4, help="repeat the regenerated demos this many times")
    parser.add_argument("--format", default="lerobot-v21", help="sink: lerobot-v21, lerobot-v30, libero-hdf5, hdf5")
    parser.add_argument("--layout", default="same", help="same or openpi-libero")
    parser.add_argument("--trials", type=int, default=2, help="interleaved runs of each measurement (best kept)")
    args = parser.parse_args()
    os.environ.setdefault("MUJOCO_GL", "osmesa")

    folder = Path(tempfile.mkdtemp(prefix="aimbot-bench-"))
    try:
        source, spec = make_source(folder, args.size, args.episodes, args.steps, args.repeat)
        suffix = ".hdf5" if "hdf5" in args.format else ""
        # Warm-up (numba compilation, codec start-up) so that both sides are measured warm; then the best
        # of --trials interleaved runs of each (the machine may be shared).
        job(source, spec, folder / f"warm{suffix}", args.format, args.layout, 1)
        base_s = one_s = two_s = float("inf")
        for trial in range(args.trials):
            frames, seconds = plain_copy(source, folder / f"plain{trial}{suffix}", args.format, args.layout)
            base_s = min(base_s, seconds)
            one, seconds = job(source, spec, folder / f"one{trial}{suffix}", args.format, args.layout, 1)
            one_s = min(one_s, seconds)
            two, seconds = job(source, spec, folder / f"two{trial}{suffix}", args.format, args.layout, 2)
            two_s = min(two_s, seconds)
        start = time.perf_counter()
        verified, _ = job(source, spec, folder / f"one0{suffix}", args.format, args.layout, 1, verify=True)
        verify_s = time.perf_counter() - start
        cpus = os.cpu_count()
        print(f"dataset: {frames} frames ({args.episodes} demos x {args.repeat} repeats x {args.steps} steps), "
              f"{args.size}x{args.size}, 2 cameras, sink {args.format} ({args.layout}), {cpus} CPUs")  # fmt: skip
        print(f"plain decode + re-encode (baseline):  {frames / base_s:8.1f} frames/s  ({base_s:.2f} s)")
        print(f"AimBot job, 1 worker:                 {one.frames / one_s:8.1f} frames/s  ({one_s:.2f} s)")
        print(f"AimBot job, 2 workers:                {two.frames / two_s:8.1f} frames/s  ({two_s:.2f} s)")
        print(f"AimBot core share of the task time:   {100 * one.aimbot_share:8.2f} %  (target < 5 %)")
        print(f"job overhead over the baseline:       {100 * (one_s - base_s) / one_s:8.2f} %  (1 - baseline / job)")
        print(f"speed-up 1 -> 2 workers:              {one_s / two_s:8.2f} x")
        checked = verified.verified
        print(f"final verification (resumed run, all skipped, re-read + check): {verify_s:.2f} s, "
              f"{checked.exact_columns} exact columns, {checked.decoded_videos} videos")  # fmt: skip
    finally:
        shutil.rmtree(folder, ignore_errors=True)


if __name__ == "__main__":
    main()
