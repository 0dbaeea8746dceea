"""The DrawCues transform's share of a data-loader step, video decoding included, on CPU.

Builds, in a temporary folder, the episode a LeRobot dataset would hold: the synthetic scene's front and
wrist cameras as mp4 videos (libx264, keyframe every 2 frames, as LeRobot encodes for random access)
and their depth as 12-bit lossless HEVC (LeRobot v3.0's depth-video convention, all keyframes), plus the camera and
end-effector features. A map-style dataset then decodes each sample as LeRobot does (open the file,
seek to the keyframe before the timestamp, decode up to the frame: aimbot.datasets.video), and a
shuffling DataLoader collates batches. Measured in one run, on one core:

1. a loader step without cues: decode + collate of one batch, then the transform on that collated batch
   (the CPU-after-collation placement), drawing into copies and in place;
2. loader steps with the transform applied per sample inside the dataset (the worker placement), against
   the step without cues.

Target: the transform <= 5% of a step.

    python benchmarks/bench_torch_loader.py [--size 256] [--frames 256] [--batch 32] [--steps 5]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from dataclasses import replace
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from aimbot.datasets.video import VideoCodec, decode_depth, decode_rgb, encode_depth, encode_rgb  # noqa: E402
from aimbot.torch import DrawCues  # noqa: E402
from aimbot.torch.synthetic import FRONT, WRIST, SyntheticFrames  # noqa: E402

FPS = 20.0
TARGET = 0.05


class DecodedFrames(torch.utils.data.Dataset):
    """Samples decoded from the episode's videos, with the features of :class:`SyntheticFrames`."""

    def __init__(self, folder: Path, features: dict[str, torch.Tensor], transform: DrawCues | None = None):
        self.folder, self.features, self.transform = folder, features, transform

    def __len__(self) -> int:
        return len(self.features["index"])

    def __getitem__(self, index: int) -> dict[str, torch.Tensor]:
        start, end = index / FPS, (index + 1) / FPS
        sample = {key: value[index] for key, value in self.features.items()}
        for key in (FRONT, WRIST):
            rgb = decode_rgb(self.folder / f"{key}.mp4", start_s=start, end_s=end)[0]
            sample[key] = torch.from_numpy(rgb).permute(2, 0, 1).float() / 255
            depth = decode_depth(self.folder / f"{key}_depth.mp4", start_s=start, end_s=end)[0]
            sample[key + "_depth"] = torch.from_numpy(depth)[None]
        return sample if self.transform is None else self.transform(sample)


def write_episode(folder: Path, size: int, frames: int) -> dict[str, torch.Tensor]:
    """Encode the synthetic episode's videos into ``folder``; returns the non-video features, stacked."""
    source = SyntheticFrames(length=frames, width=size, height=size)
    samples = [source[i] for i in range(frames)]
    for key in (FRONT, WRIST):
        rgb = np.stack([(s[key].permute(1, 2, 0) * 255).round().byte().numpy() for s in samples])
        encode_rgb(folder / f"{key}.mp4", rgb, FPS, VideoCodec(gop=2))
        depth = np.stack([s[key + "_depth"][0].numpy() for s in samples])
        # Every depth frame a keyframe, as LeRobot v3.0 encodes depth.
        encode_depth(folder / f"{key}_depth.mp4", np.where(np.isfinite(depth), depth, 0.0), FPS, gop=1)
    videos = {FRONT, WRIST, FRONT + "_depth", WRIST + "_depth"}
    return {key: torch.stack([s[key] for s in samples]) for key in samples[0] if key not in videos}


def timed_steps(loader, steps: int, transform: DrawCues | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Seconds of each of ``steps`` steps: loading a batch, and the transform on it (0 without one).

    Rows ``(wall, cpu)``: wall-clock seconds, and CPU seconds of this process (decoder threads included),
    which a machine shared with other work inflates far less.
    """
    load, draw = [], []
    batches = iter(loader)
    next(batches)  # warm-up: first decode, first transform
    for _ in range(steps):
        start, start_cpu = time.perf_counter(), time.process_time()
        batch = next(batches)
        loaded, loaded_cpu = time.perf_counter(), time.process_time()
        if transform is not None:
            transform(batch)
        load.append((loaded - start, loaded_cpu - start_cpu))
        draw.append((time.perf_counter() - loaded, time.process_time() - loaded_cpu))
    return np.array(load).T, np.array(draw).T


def share(part: float, whole: float) -> str:
    return f"{part / whole:5.1%} (target <= {TARGET:.0%}: {'ok' if part / whole <= TARGET else 'BELOW TARGET'})"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--frames", type=int, default=256)
    parser.add_argument("--batch", type=int, default=32)
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--style", default="default")
    args = parser.parse_args()
    torch.set_num_threads(1)
    draw = SyntheticFrames.draw_cues(args.style, drop_depth=True)
    in_place = replace(draw, inplace=True)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        features = write_episode(folder, args.size, args.frames)
        print(
            f"DrawCues share of a loader step: {args.size}x{args.size}, 2 cameras (fixed + wrist) with depth, "
            f"batch {args.batch}, style {args.style}, PyAV decoding, one core"
        )

        def loader(transform: DrawCues | None = None):
            dataset = DecodedFrames(folder, features, transform)
            generator = torch.Generator().manual_seed(0)
            return torch.utils.data.DataLoader(dataset, batch_size=args.batch, shuffle=True, generator=generator)

        # Medians are what a step costs here; on a shared machine a step now and then waits for the CPU,
        # so the fastest step of each kind is printed too (the cost when the process has its core).
        print("  loader step without cues (decode 4 frames/sample + collate), then DrawCues; median | fastest:")
        medians = (("median", 0, np.median), ("fastest", 0, np.min), ("cpu med", 1, np.median))
        print("  (cpu med: median CPU time of the process, less sensitive to other work on the machine)")
        for placement, transform in (("on the collated batch", draw), ("in place on the collated batch", in_place)):
            load, cues = timed_steps(loader(), args.steps, transform)
            for name, row, pick in medians:
                step, drawn = float(pick(load[row])), float(pick(cues[row]))
                print(
                    f"  {placement:31s} {name:7s}: step {step * 1e3:7.1f} ms + cues {drawn * 1e3:6.1f} ms = "
                    f"{share(drawn, step + drawn)}"
                )
        for placement, transform in (("per sample in the dataset", draw), ("in place per sample", in_place)):
            with_cues, _ = timed_steps(loader(transform), args.steps)
            for name, row, pick in medians:
                step, plain = float(pick(with_cues[row])), float(pick(load[row]))
                print(
                    f"  {placement:31s} {name:7s}: step {step * 1e3:7.1f} ms, cues "
                    f"{share(max(step - plain, 0.0), step)} against the step without"
                )


if __name__ == "__main__":
    main()
