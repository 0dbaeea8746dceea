"""Load datasets with LeRobot's own ``LeRobotDataset`` and dump what it returns, for the tests to compare.

Runs inside an isolated LeRobot venv (``make .venv-lerobot-v30`` / ``-v21`` / ``-v07``), never in
aimbot's own environment: it imports nothing from aimbot. Usage::

    python lerobot_dump.py ROOT OUT_DIR [ROOT OUT_DIR ...] [--delta KEY=N]

One process loads several datasets (importing LeRobot takes most of the time). For each it writes
``OUT_DIR/frames.npz`` (per frame, in dataset order: every tensor LeRobot returns; camera frames as LeRobot
gives them, float32 ``(C, H, W)`` in [0, 1]) and ``OUT_DIR/meta.json`` (LeRobot's version, fps, counts,
per-frame task strings, features, camera keys, statistics, episodes metadata). ``--delta KEY=N`` asks for
``N`` future frames of ``KEY`` the way openpi's data loader does
(``delta_timestamps={KEY: [t / fps for t in range(N)]}``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # a local dataset: any hub access is a failure

import numpy as np  # noqa: E402


def _jsonable(value: Any) -> Any:
    if hasattr(value, "to_dict") and not isinstance(value, dict):  # LeRobot 0.6+'s DatasetInfo
        return _jsonable(value.to_dict())
    if hasattr(value, "tolist"):
        return value.tolist()
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return value


def _episodes(meta: Any) -> list[dict[str, Any]]:
    """Episodes metadata as LeRobot holds it: a dict of dicts (0.3.x) or a HF dataset (0.4.x)."""
    episodes = meta.episodes
    if isinstance(episodes, dict):
        return [_jsonable(episodes[k]) for k in sorted(episodes)]
    return [_jsonable(episodes[i]) for i in range(len(episodes))]


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("paths", type=Path, nargs="+", help="ROOT OUT_DIR pairs")
    parser.add_argument("--delta", default=None, help="KEY=N: N future frames of KEY, as openpi asks for")
    args = parser.parse_args()
    if len(args.paths) % 2:
        parser.error("paths: give ROOT OUT_DIR pairs")
    for root, out in zip(args.paths[::2], args.paths[1::2], strict=True):
        dump(root, out, args.delta)
    return 0


def dump(root: Path, out: Path, delta: str | None) -> None:
    """Load ``root`` with ``LeRobotDataset`` and write ``out/frames.npz`` and ``out/meta.json``."""
    import lerobot
    from lerobot.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    meta = LeRobotDatasetMetadata("aimbot/test", root=root)
    delta_timestamps = None
    if delta:
        key, n = delta.split("=")
        delta_timestamps = {key: [t / meta.fps for t in range(int(n))]}
    dataset = LeRobotDataset("aimbot/test", root=root, delta_timestamps=delta_timestamps)

    columns: dict[str, list[np.ndarray]] = {}
    tasks: list[str] = []
    for i in range(len(dataset)):
        item = dataset[i]
        tasks.append(item["task"])
        for key, value in item.items():
            if hasattr(value, "numpy"):
                columns.setdefault(key, []).append(value.numpy())
    out.mkdir(parents=True, exist_ok=True)
    np.savez(out / "frames.npz", **{k: np.stack(v) for k, v in columns.items()})
    stats = {key: {name: _jsonable(v) for name, v in st.items()} for key, st in (dataset.meta.stats or {}).items()}
    report = {
        "lerobot_version": lerobot.__version__,
        "codebase_version": _jsonable(dataset.meta.info)["codebase_version"],
        "fps": dataset.fps,
        "num_frames": dataset.num_frames,
        "num_episodes": dataset.num_episodes,
        "len": len(dataset),
        "tasks": tasks,
        "features": _jsonable(dataset.features),
        "camera_keys": list(dataset.meta.camera_keys),
        "video_keys": list(dataset.meta.video_keys),
        "stats": stats,
        "episodes": _episodes(dataset.meta),
        "info": _jsonable(dataset.meta.info),
    }
    (out / "meta.json").write_text(json.dumps(report))


if __name__ == "__main__":
    sys.exit(main())
