"""Train a small policy on images with AimBot cues drawn on the fly by the data loader (plain PyTorch).

    python scripts/train_with_cues.py [--steps 20] [--style default] [--device cpu|cuda]

The dataset (aimbot.torch.synthetic.SyntheticFrames) stands in for a "drawable" dataset: RGB, depth and
camera features per frame. Batches are collated on CPU, moved to the device, and DrawCues draws the
style's cues there, drops the depth, and hands the images to the policy: a tiny CNN that regresses the
end-effector position from both cameras (a stand-in objective; any policy takes the same batch).
"""

from __future__ import annotations

import argparse

import torch
from torch import nn

from aimbot.torch.synthetic import FRONT, WRIST, SyntheticFrames


def policy() -> nn.Module:
    """Two camera images (6 channels) -> end-effector position (3)."""
    return nn.Sequential(
        nn.Conv2d(6, 16, 5, stride=4),
        nn.ReLU(),
        nn.Conv2d(16, 32, 3, stride=2),
        nn.ReLU(),
        nn.AdaptiveAvgPool2d(1),
        nn.Flatten(),
        nn.Linear(32, 3),
    )


def train(steps: int, style: str, device: str, batch_size: int = 8, size: int = 96) -> list[float]:
    """Run ``steps`` optimiser steps; returns the losses."""
    dataset = SyntheticFrames(length=steps * batch_size, width=size, height=size)
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=True)
    draw = SyntheticFrames.draw_cues(style, drop_depth=True)
    model = policy().to(device)
    optimiser = torch.optim.Adam(model.parameters(), lr=1e-3)
    losses = []
    for batch in loader:
        batch = draw({key: value.to(device) for key, value in batch.items()})
        assert FRONT + "_depth" not in batch  # the policy never sees depth
        images = torch.cat([batch[FRONT], batch[WRIST]], dim=1)
        loss = nn.functional.mse_loss(model(images), batch["observation.state"][:, :3])
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        losses.append(float(loss))
    return losses


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=20)
    parser.add_argument("--style", default="default")
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    args = parser.parse_args()
    losses = train(args.steps, args.style, args.device)
    print(f"{len(losses)} steps on {args.device} with {args.style} cues: loss {losses[0]:.4f} -> {losses[-1]:.4f}")


if __name__ == "__main__":
    main()
