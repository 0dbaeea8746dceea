"""Record a dataset with LeRobot's own writer (``LeRobotDataset.create``, ``add_frame``, ``save_episode``), as a
LeRobot user recording a real arm would: cameras as videos, depth as LeRobot's native depth features, joint angles.

Runs inside the isolated LeRobot 0.7 venv (``make .venv-lerobot-v07``); it imports nothing from aimbot. Usage::

    python lerobot_record.py FRAMES.npz FEATURES.json ROOT --fps FPS

``FRAMES.npz`` holds, per feature name of ``FEATURES.json`` (LeRobot's feature dicts), the frames of all episodes
stacked, plus ``episode_index`` (which episode each frame belongs to) and ``task`` (one string per episode).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

os.environ.setdefault("HF_HUB_OFFLINE", "1")  # a local dataset: any hub access is a failure

import numpy as np  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("frames", type=Path)
    parser.add_argument("features", type=Path)
    parser.add_argument("root", type=Path)
    parser.add_argument("--fps", type=int, required=True)
    args = parser.parse_args()
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features = json.loads(args.features.read_text())
    for feature in features.values():
        feature["shape"] = tuple(feature["shape"])
    data = np.load(args.frames)
    episodes, tasks = data["episode_index"], [str(t) for t in data["task"]]
    dataset = LeRobotDataset.create(
        "aimbot/recorded", fps=args.fps, features=features, root=args.root, robot_type="panda"
    )
    for episode in np.unique(episodes):
        for t in np.flatnonzero(episodes == episode):
            frame = {key: data[key][t] for key in features}
            dataset.add_frame({**frame, "task": tasks[int(episode)]})
        dataset.save_episode()
    dataset.finalize()
    return 0


if __name__ == "__main__":
    sys.exit(main())
