"""The DrawCues transform's share of a data-loader step, video decoding included, on CPU.

Builds, in a temporary folder, the episode a LeRobot dataset would hold: the synthetic scene's front and
wrist cameras as mp4 videos (libx264, keyframe every 2 frames, as LeRobot encodes for random access)
and their depth as 12-bit lossless HEVC (LeRobot v3.0's depth-video convention, all keyframes), plus the camera and
end-effector features. A map-style dataset then decodes each sample as LeRobot does (open the file,
seek to the keyframe before the timestamp, decode up to the frame: aimbot.datasets.video), and a
shuffling DataLoader collates batches. Measured in one run, on one core, the kinds of step taking turns:

1. a loader step without cues: decode + collate of one batch, then the transform on that collated batch
   (the CPU-after-collation placement: the tensor engine), drawing into copies and in place;
2. loader steps with the transform applied per sample inside the dataset (the worker placement: the
   numba core, view by view), drawing into copies and in place, against the step without cues.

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


class Clock:
    """Wall-clock and process CPU seconds (decoder threads included) of the code between ``start`` and
    ``stop``; CPU time is what a machine shared with other work inflates least."""

    def start(self) -> None:
        self.wall, self.cpu = time.perf_counter(), time.process_time()

    def stop(self) -> np.ndarray:
        return np.array([time.perf_counter() - self.wall, time.process_time() - self.cpu])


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
            f"batch {args.batch}, style {args.style}, PyAV decoding, one core, {args.steps} steps of each kind"
        )

        def loader(transform: DrawCues | None = None):
            dataset = DecodedFrames(folder, features, transform)
            generator = torch.Generator().manual_seed(0)
            epochs = torch.utils.data.DataLoader(dataset, batch_size=args.batch, shuffle=True, generator=generator)
            batches = (batch for _ in iter(int, 1) for batch in epochs)  # epoch after epoch
            next(batches)  # warm-up: first decode, first transform (kernels loaded)
            return batches

        # The kinds of step take turns, so load from other work on the machine falls on all of them alike.
        plain, per_sample, per_sample_in_place = loader(), loader(draw), loader(in_place)
        times: dict[str, list[np.ndarray]] = {
            k: [] for k in ("plain", "batch", "batch in place", "per sample", "per sample in place")
        }
        clock = Clock()
        draw(next(plain))
        for _ in range(args.steps):
            clock.start()
            batch = next(plain)
            times["plain"].append(clock.stop())
            fresh = {key: value.clone() for key, value in batch.items()}
            clock.start()
            draw(batch)
            times["batch"].append(clock.stop())
            clock.start()
            in_place(fresh)
            times["batch in place"].append(clock.stop())
            for name, batches in (("per sample", per_sample), ("per sample in place", per_sample_in_place)):
                clock.start()
                next(batches)
                times[name].append(clock.stop())
        print("  loader step without cues: decode 4 frames/sample + collate; then where DrawCues runs:")
        for row, label in ((0, "wall-clock median"), (1, "CPU-time median")):
            step = {name: float(np.median([t[row] for t in values])) for name, values in times.items()}
            print(f"  {label} (CPU time: of the process, less sensitive to other work on the machine)")
            print(f"    plain loader step                      {step['plain'] * 1e3:7.1f} ms")
            for name in ("batch", "batch in place"):
                print(
                    f"    on the collated batch{' in place' if 'place' in name else ' (copies)':10s}        "
                    f"+{step[name] * 1e3:6.1f} ms: {share(step[name], step['plain'] + step[name])}"
                )
            for name in ("per sample", "per sample in place"):
                extra = max(step[name] - step["plain"], 0.0)
                print(
                    f"    per sample in the dataset{' in place' if 'place' in name else ' (copies)':10s}    "
                    f"{step[name] * 1e3:7.1f} ms: {share(extra, step[name])} against the plain step"
                )


if __name__ == "__main__":
    main()
