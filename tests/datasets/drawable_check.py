"""Run in LeRobot 0.4's environment (tests/datasets/test_drawable.py): cues drawn on a drawable dataset read by
LeRobot's own ``LeRobotDataset``, by the DrawCues transform, against the numba core.

    python drawable_check.py ROOT OUT.json

DrawCues is configured from the dataset's own ``aimbot["drawable"]["spec"]`` record (in meta/info.json). Each
sample is drawn alone (the transform's per-sample route) and in a collated batch (the tensor engine, float32 and float64
coordinates); the core draws the same
frames from the same features (uint8 RGB, metres, ``aimbot.Camera`` / ``aimbot.EndEffector``). Writes the pixel
differences (in 8-bit levels) and counts to OUT.json.
"""

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

import aimbot
from aimbot.datasets.lerobot import with_feature_metadata
from aimbot.torch import CameraFeatures, DrawCues, EndEffectorFeatures

root, out = Path(sys.argv[1]), Path(sys.argv[2])
spec = with_feature_metadata(json.loads((root / "meta/info.json").read_text()))["aimbot"]["drawable"]["spec"]
gripper, ee_spec = spec["gripper"], spec["end_effector"]
draw = DrawCues(
    cameras=tuple(
        CameraFeatures(cam["rgb"], cam["depth"], cam["kind"], K=cam["K"], cam_from_world=cam["cam_from_world"])
        for cam in spec["cameras"].values()
    ),
    ee=EndEffectorFeatures(
        position=ee_spec["position"],
        rotation=ee_spec["rotation"],
        rotation_format=ee_spec["rotation_convention"],
        is_open=gripper["key"],
        open_threshold=gripper["threshold"],
        open_if="below" if gripper["open_when"] == "below" else "above",
    ),
    style="default",
    drop_depth=True,
)
dataset = LeRobotDataset("aimbot/drawable", root=root)
samples = [dataset[i] for i in range(len(dataset))]
collated = torch.utils.data.default_collate(samples)
batch = draw(collated)
batch64 = dataclasses.replace(draw, dtype=torch.float64)(collated)  # the engine at the core's precision
result = {"frames": len(samples), "lerobot_version": __import__("lerobot").__version__, "cameras": {}}


def feature(sample, reference):
    key, _, index = reference.partition("[")
    values = sample[key].double().numpy()
    return values[int(index.rstrip("]"))] if index else values


for name, cam in spec["cameras"].items():
    alone_levels, batch_levels, batch64_levels, drawn_frames = [], [], [], 0
    for i, sample in enumerate(samples):
        rgb = (sample[cam["rgb"]].permute(1, 2, 0) * 255).round().to(torch.uint8).numpy()
        depth = sample[cam["depth"]][0].numpy()
        # LeRobot's naming stores K and poses flat, (9,) and (16,) row-major
        K, cam_from_world = (
            feature(sample, cam["K"]).reshape(3, 3),
            feature(sample, cam["cam_from_world"]).reshape(4, 4),
        )
        camera = aimbot.Camera(K, cam_from_world, rgb.shape[1], rgb.shape[0])
        command = feature(sample, gripper["key"])
        is_open = bool(
            command < gripper["threshold"] if gripper["open_when"] == "below" else command > gripper["threshold"]
        )
        ee = aimbot.EndEffector(
            feature(sample, ee_spec["position"]),
            feature(sample, ee_spec["rotation"]),
            is_open,
            ee_spec["rotation_convention"].removeprefix("quat_"),
        )
        cue = aimbot.shooting_line if cam["kind"] == "fixed" else aimbot.reticle
        expected = cue(rgb, depth, camera, ee, style="default").astype(np.float64)
        drawn_frames += bool((expected != rgb).any())
        alone = draw(sample)[cam["rgb"]].permute(1, 2, 0).double().numpy() * 255
        batched = batch[cam["rgb"]][i].permute(1, 2, 0).double().numpy() * 255
        alone_levels.append(np.abs(alone - expected).max(axis=-1))
        batch_levels.append(np.abs(batched - expected).max(axis=-1))
        batched64 = batch64[cam["rgb"]][i].permute(1, 2, 0).double().numpy() * 255
        batch64_levels.append(np.abs(batched64 - expected).max(axis=-1))
        assert cam["depth"] not in draw(sample)
    alone_levels, batch_levels, batch64_levels = map(np.stack, (alone_levels, batch_levels, batch64_levels))
    result["cameras"][name] = {
        "kind": cam["kind"],
        "frames_with_cue": drawn_frames,
        "per_sample_max_levels": float(alone_levels.max()),
        "batch_max_levels": float(batch_levels.max()),
        "batch_share_over_1_level": float((batch_levels > 1).mean()),
        "batch_float64_max_levels": float(batch64_levels.max()),
        "depth_shape": list(samples[0][cam["depth"]].shape),
    }
out.write_text(json.dumps(result))
print("ok")
