"""Seconds ``aimbot view`` takes for one episode, beside reading that episode alone, in one run.

Builds a source in a temporary folder (a scripted robosuite Lift demo regenerated from its states with RGB + depth +
cameras, two cameras, as ``aimbot regenerate`` writes it, the spec beside it), then measures:

1. baseline: ``reader.read_episode`` (what any viewer pays to load the episode);
2. ``dataset_track``: read + the spec's inputs (upright images, cameras, EE) + the cue drawn on every frame;
3. ``write_recording``: logging to rerun and writing the ``.rrd`` file;

and prints frames/s, the shares and the size of the ``.rrd`` beside the raw bytes of the logged arrays.

Usage: ``python benchmarks/bench_view.py [--size 128] [--steps 100] [--trials 3]``. Needs robosuite + MUJOCO_GL
(osmesa/egl) to make the source, h5py and rerun-sdk.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path


def main() -> None:
    from aimbot.datasets.hdf5 import Hdf5Reader
    from aimbot.datasets.regenerate import RegenerateConfig, record_scripted_lift, regenerate_dataset
    from aimbot.sim.gl import configure_headless_gl
    from aimbot.viewer import dataset_track, write_recording

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=128, help="render size (square), pixels")
    parser.add_argument("--steps", type=int, default=100, help="frames in the episode")
    parser.add_argument("--trials", type=int, default=3, help="runs of each measurement (the fastest is kept)")
    args = parser.parse_args()
    configure_headless_gl()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        recorded = record_scripted_lift(folder / "recorded", episodes=1, steps=args.steps)
        source = folder / "lift.hdf5"
        config = RegenerateConfig(("agentview", "robot0_eye_in_hand"), args.size, args.size, "states")
        regenerate_dataset(recorded, source, config, workers=1, progress=False)
        reader = Hdf5Reader(source)
        index = reader.episode_indices()[0]
        frames = reader.episode_length(index)
        dataset_track(source, index)  # compile (or load) the cue kernels once, outside the timings
        read_s, track_s, write_s = [], [], []
        out = folder / "episode.rrd"
        for _ in range(args.trials):
            start = time.perf_counter()
            Hdf5Reader(source).read_episode(index)
            read_s.append(time.perf_counter() - start)
            start = time.perf_counter()
            track = dataset_track(source, index)
            track_s.append(time.perf_counter() - start)
            start = time.perf_counter()
            write_recording(track, out)
            write_s.append(time.perf_counter() - start)
        logged = sum(a.nbytes for c in track.cameras.values() for a in (c.raw, c.augmented, c.depth) if a is not None)
        read, draw, write = min(read_s), min(track_s), min(write_s)
        total = draw + write
        print(f"episode: {frames} frames, 2 cameras at {args.size}x{args.size} (raw + augmented RGB, float32 depth)")
        print(f"baseline read_episode:        {read:6.2f} s")
        print(f"dataset_track (read + draw):  {draw:6.2f} s  ({draw / read:.1f}x the read)")
        print(f"write_recording (rerun, rrd): {write:6.2f} s")
        print(f"aimbot view total:            {total:6.2f} s  ({frames / total:.0f} frames/s; "
              f"rerun logging {write / total:.0%} of it)")  # fmt: skip
        print(f".rrd size: {out.stat().st_size / 1e6:.1f} MB for {logged / 1e6:.1f} MB of logged arrays")


if __name__ == "__main__":
    main()
