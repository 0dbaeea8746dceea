"""Train a small policy on a LeRobot dataset read by LeRobot's own ``LeRobotDataset``, cues drawn on the fly.

    python scripts/train_lerobot_with_cues.py ROOT [--steps 5] [--style random] [--device cpu|cuda]
        [--camera fixed:IMAGE:DEPTH:K:CAM_FROM_WORLD] [--camera wrist:IMAGE:DEPTH:K:EE_FROM_CAM]
        [--position observation.state[0:3]] [--rotation observation.state[3:7]] --rotation-format quat_xyzw
        [--gripper observation.state[7]] [--open-threshold 0.06] [--depth-scale S]

ROOT is a "drawable" LeRobot dataset (v3.0 for lerobot 0.4): per camera RGB, depth, and the camera's
``K`` and ``cam_from_world`` (a fixed camera) or ``ee_from_cam`` (a wrist camera) as features, plus the
end-effector pose and gripper state. The feature keys are arguments, so any dataset that stores these
works; the defaults are the layout tests/torch/test_lerobot_example.py writes with aimbot's own LeRobot
writer. LeRobot's data loader collates
batches on CPU; ``DrawCues`` draws the style's cues on the collated batch (on ``--device``), drops the
depth, and hands the images to the policy: a tiny CNN regressing the next action from all cameras (a
stand-in objective; any policy takes the same batch).

Runs where both LeRobot (``pip install lerobot``) and aimbot (``pip install 'aimbot[torch]'``) are
installed; aimbot's CI runs it in LeRobot 0.4's own environment (``make .venv-lerobot-v30-cues``).
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence
from pathlib import Path

import torch
from torch import nn

from aimbot.torch import CameraFeatures, DrawCues, EndEffectorFeatures

DEFAULT_CAMERAS = (
    "fixed:observation.images.front:observation.images.front_depth:observation.front.K:observation.front.cam_from_world",
    "wrist:observation.images.wrist:observation.images.wrist_depth:observation.wrist.K:observation.wrist.ee_from_cam",
)


def camera_features(spec: str, depth_scale: float | None = None) -> CameraFeatures:
    """``"KIND:IMAGE:DEPTH:K:POSE"`` -> :class:`CameraFeatures`; POSE is ``cam_from_world`` (fixed) or ``ee_from_cam``
    (wrist)."""
    parts = spec.split(":")
    if len(parts) != 5:
        raise SystemExit(f"--camera {spec!r}: expected KIND:IMAGE:DEPTH:K:POSE (KIND fixed or wrist)")
    kind, image, depth, K, pose = parts
    if kind not in ("fixed", "wrist"):
        raise SystemExit(f"--camera {spec!r}: KIND is {kind!r}, use fixed or wrist")
    pose_key = {"cam_from_world": pose} if kind == "fixed" else {"ee_from_cam": pose}
    return CameraFeatures(image, depth, kind, K, depth_scale=depth_scale, **pose_key)  # type: ignore[arg-type]


def policy(cameras: int, actions: int) -> nn.Module:
    """``3 * cameras`` image channels -> ``actions`` values."""
    return nn.Sequential(
        nn.Conv2d(3 * cameras, 16, 5, stride=4),
        nn.ReLU(),
        nn.Conv2d(16, 32, 3, stride=2),
        nn.ReLU(),
        nn.AdaptiveAvgPool2d(1),
        nn.Flatten(),
        nn.Linear(32, actions),
    )


def train(
    root: str | Path,
    draw: DrawCues,
    *,
    steps: int = 5,
    batch_size: int = 4,
    device: str = "cpu",
    action_key: str = "action",
    repo_id: str = "aimbot/drawable",
) -> tuple[list[float], int]:
    """Run ``steps`` optimiser steps over ``root`` read by ``LeRobotDataset``.

    Returns:
        The losses, and the number of pixels the cues changed in the first batch (all cameras).
    """
    from lerobot.datasets.lerobot_dataset import LeRobotDataset  # LeRobot is this script's, not aimbot's, dependency

    dataset = LeRobotDataset(repo_id, root=root)
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=True, drop_last=True)
    actions = dataset.meta.features[action_key]["shape"][0]
    model = policy(len(draw.cameras), actions).to(device)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    losses: list[float] = []
    drawn_pixels = 0
    while len(losses) < steps:
        for batch in loader:
            batch = {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}
            before = [batch[camera.image].clone() for camera in draw.cameras] if not losses else []
            batch = draw(batch)
            for camera, image in zip(draw.cameras, before, strict=False):  # the first batch: what the cues changed
                drawn_pixels += int((batch[camera.image] != image).any(-3).sum())
            for camera in draw.cameras:
                assert camera.depth not in batch  # the policy never sees depth
            images = torch.cat([batch[camera.image] for camera in draw.cameras], dim=1)
            loss = nn.functional.mse_loss(model(images), batch[action_key].float())
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            losses.append(float(loss))
            if len(losses) == steps:
                break
    return losses, drawn_pixels


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("root", help="LeRobot dataset folder (meta/info.json inside)")
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--style", default="default", help="an aimbot preset, e.g. default, random, bullseye")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--camera", action="append", help="KIND:IMAGE:DEPTH:K:POSE (repeat per camera)")
    parser.add_argument("--depth-scale", type=float, default=None, help="metres per unit of integer depth")
    parser.add_argument("--position", default="observation.state[0:3]")
    parser.add_argument("--rotation", default="observation.state[3:7]")
    parser.add_argument(
        "--rotation-format", required=True, choices=("quat_xyzw", "quat_wxyz", "axis_angle", "matrix"),
        help="how --rotation is stored (required: no quaternion order is assumed)",
    )  # fmt: skip
    parser.add_argument("--gripper", default="observation.state[7]", help="gripper state feature (open above)")
    parser.add_argument("--open-threshold", type=float, default=0.06)
    parser.add_argument("--action", default="action", help="the feature the policy regresses")
    parser.add_argument("--json", type=Path, default=None, help="write the losses here")
    args = parser.parse_args(argv)
    draw = DrawCues(
        cameras=tuple(camera_features(spec, args.depth_scale) for spec in (args.camera or DEFAULT_CAMERAS)),
        ee=EndEffectorFeatures(
            position=args.position,
            rotation=args.rotation,
            rotation_format=args.rotation_format,
            is_open=args.gripper,
            open_threshold=args.open_threshold,
            gripper_width_m=args.gripper,
        ),
        style=args.style,
        drop_depth=True,
        inplace=True,  # the collated batch is fresh: nothing else holds it
    )
    losses, drawn_pixels = train(
        args.root, draw, steps=args.steps, batch_size=args.batch_size, device=args.device, action_key=args.action
    )
    print(
        f"{len(losses)} steps on {args.device} with {args.style} cues ({drawn_pixels} pixels drawn in the first "
        f"batch): loss {losses[0]:.4f} -> {losses[-1]:.4f}"
    )
    if args.json is not None:
        info = {"losses": losses, "drawn_pixels": drawn_pixels, "torch": torch.__version__}
        args.json.write_text(json.dumps(info))


if __name__ == "__main__":
    main()
