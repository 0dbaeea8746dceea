"""``aimbot view DATASET``: command-line entry of :mod:`aimbot.viewer` (standard library only at import time)."""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any


def default_output(dataset: str | Path, episode: int) -> Path:
    """``<dataset name>_episode<N>.rrd`` beside the dataset (file or LeRobot folder), or in the current
    directory when that folder cannot be written."""
    import os

    path = Path(dataset).absolute()
    name = f"{path.stem if path.is_file() else path.name}_episode{episode}.rrd"
    folder = path.parent
    return folder / name if os.access(folder, os.W_OK) else Path.cwd() / name


def _view(args: argparse.Namespace) -> int:
    from aimbot.cues import CueStack
    from aimbot.errors import InputError
    from aimbot.io import output_file
    from aimbot.viewer.episode import dataset_track
    from aimbot.viewer.recording import import_rerun, write_recording

    if args.out is not None:
        output_file(args.out, "--out", (".rrd",))  # checked before any work
    if args.style is not None:
        try:
            CueStack.resolve(args.style)
        except InputError as error:  # "style: is ...": the flag's own name
            raise type(error)(f"--{error}") from None
    import_rerun()
    start = time.perf_counter()
    track = dataset_track(args.dataset, args.episode, args.spec, args.style)
    out = args.out if args.out is not None else default_output(args.dataset, int(track.index or 0))
    written = write_recording(track, out)
    cameras = ", ".join(track.cameras) or "none"
    made = f"; augmented images {track.augmented_from}" if track.augmented_from else "; no spec: images as stored"
    print(f"aimbot view: {track.name}, {track.frames} frames, cameras {cameras}{made} "
          f"({time.perf_counter() - start:.1f} s)")  # fmt: skip
    print(f"wrote {written} (open it with: rerun {written})")
    return 0


def add_commands(subparsers: Any) -> None:
    """Register ``view`` on the ``aimbot`` command's subparsers."""
    p = subparsers.add_parser(
        "view",
        help="log one episode of a dataset to a rerun recording (.rrd)",
        description="Log one episode to rerun: raw and augmented images per camera, depth, the cameras' "
        "frustums and the end-effector path in 3D, the gripper state over time (timeline 'frame'). "
        "The spec is --spec, else the dataset's own (an aimbot augment output), else the <stem>.aimbot.toml "
        "aimbot regenerate writes beside an HDF5 file; without one, images and depth are logged as stored. "
        "Augmented images: an aimbot augment output's own, else drawn with --style. Writes an .rrd file "
        "(open it with `rerun FILE.rrd`). Needs rerun-sdk: pip install 'aimbot[view]'.",
    )
    p.add_argument("dataset", help="robomimic/LIBERO .hdf5 file or LeRobot dataset directory (v2.1 or v3.0)")
    p.add_argument("--episode", type=int, default=None, help="episode index (default: the first)")
    p.add_argument("--spec", default=None, help="TOML spec mapping the dataset's keys to AimBot's inputs "
                   "(default: the dataset's own, else the <stem>.aimbot.toml beside it)")  # fmt: skip
    p.add_argument("--style", default=None, help="draw the cues with this style preset or stack, e.g. "
                   "default+trajectory+axes (default: the dataset's own augmented frames, else 'default'; "
                   "aimbot styles lists them)")  # fmt: skip
    p.add_argument("--out", default=None, help="output .rrd (default: <dataset>_episode<N>.rrd beside the dataset)")
    p.set_defaults(func=_view)
