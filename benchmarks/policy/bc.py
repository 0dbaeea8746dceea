"""A small CNN behaviour-cloning policy on CPU torch: two camera images in, a 4-D action out."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn


@dataclass(frozen=True)
class TrainConfig:
    """Behaviour-cloning settings.

    Attributes:
        epochs: passes over the demonstration frames.
        batch_size: frames per step.
        lr: AdamW learning rate (cosine decay to 0).
        shift_px: random-shift augmentation (pad by this many pixels, crop back), per image.
        gripper_weight: weight of the gripper's binary cross-entropy next to the translation's MSE.
    """

    epochs: int = 30
    batch_size: int = 64
    lr: float = 1e-3
    shift_px: int = 4
    gripper_weight: float = 0.5


class ViewEncoder(nn.Module):
    """Conv encoder of one ``(B, 3, H, W)`` image to a 128-D feature: four stride-2 3x3 convolutions (sized
    for a loaded CPU), the flattened map keeps where things are."""

    def __init__(self, size: int) -> None:
        super().__init__()
        cells = -(-size // 16)  # four stride-2 convolutions with padding 1
        self.net = nn.Sequential(
            nn.Conv2d(3, 16, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(32, 32, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(32, 64, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Flatten(),
            nn.Linear(64 * cells * cells, 128),
            nn.ReLU(),
        )

    def forward(self, image: torch.Tensor) -> torch.Tensor:
        return self.net(image)


class ImagePolicy(nn.Module):
    """Images of the fixed and the wrist camera -> ``(B, 4)``: translation (tanh, action units) and a
    gripper logit (> 0 closes)."""

    def __init__(self, size: int) -> None:
        super().__init__()
        self.fixed = ViewEncoder(size)
        self.wrist = ViewEncoder(size)
        self.head = nn.Sequential(nn.Linear(256, 256), nn.ReLU(), nn.Linear(256, 4))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        """``images``: ``(B, 2, 3, H, W)`` float in [0, 1]."""
        features = torch.cat([self.fixed(images[:, 0]), self.wrist(images[:, 1])], dim=1)
        out = self.head(features)
        return torch.cat([torch.tanh(out[:, :3]), out[:, 3:]], dim=1)


def to_tensor(images: np.ndarray) -> torch.Tensor:
    """``(B, 2, H, W, 3)`` uint8 -> ``(B, 2, 3, H, W)`` float in [0, 1]."""
    return torch.from_numpy(np.ascontiguousarray(images)).permute(0, 1, 4, 2, 3).float().div_(255.0)


def random_shift(images: torch.Tensor, pad: int, generator: torch.Generator) -> torch.Tensor:
    """DrQ's random shift: each image padded by ``pad`` pixels (edge replicate) and cropped back at a random
    offset; ``(B, V, 3, H, W)``."""
    if pad == 0:
        return images
    b, v, c, h, w = images.shape
    flat = images.reshape(b * v, c, h, w)
    padded = nn.functional.pad(flat, (pad, pad, pad, pad), mode="replicate")
    dx = torch.randint(0, 2 * pad + 1, (b * v,), generator=generator)
    dy = torch.randint(0, 2 * pad + 1, (b * v,), generator=generator)
    rows = (torch.arange(h)[None, :] + dy[:, None])[:, :, None].expand(-1, -1, w)
    cols = (torch.arange(w)[None, :] + dx[:, None])[:, None, :].expand(-1, h, -1)
    index = torch.arange(b * v)[:, None, None]
    out = padded.permute(0, 2, 3, 1)[index, rows, cols].permute(0, 3, 1, 2)
    return out.reshape(b, v, c, h, w)


def train(
    images: np.ndarray,
    actions: np.ndarray,
    config: TrainConfig,
    seed: int,
    log: Callable[[str], None] = print,
) -> tuple[ImagePolicy, dict[str, float]]:
    """Train an :class:`ImagePolicy` on ``(N, 2, H, W, 3)`` uint8 images and ``(N, 4)`` expert actions
    (translation in [-1, 1], gripper -1/+1). Returns the policy (eval mode) and its training figures."""
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    policy = ImagePolicy(images.shape[2])
    optimiser = torch.optim.AdamW(policy.parameters(), lr=config.lr, weight_decay=1e-4)
    n = len(actions)
    steps_per_epoch = max(1, n // config.batch_size)
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, T_max=config.epochs * steps_per_epoch)
    targets = torch.from_numpy(np.asarray(actions, dtype=np.float32))
    start = time.perf_counter()
    loss_value = float("nan")
    for epoch in range(config.epochs):
        order = torch.randperm(n, generator=generator)
        total = 0.0
        for step in range(steps_per_epoch):
            index = order[step * config.batch_size : (step + 1) * config.batch_size]
            batch = random_shift(to_tensor(images[index.numpy()]), config.shift_px, generator)
            out = policy(batch)
            target = targets[index]
            loss = nn.functional.mse_loss(out[:, :3], target[:, :3]) + config.gripper_weight * (
                nn.functional.binary_cross_entropy_with_logits(out[:, 3], (target[:, 3] > 0).float())
            )
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            schedule.step()
            total += float(loss.detach())
        loss_value = total / steps_per_epoch
        if epoch == 0 or (epoch + 1) % 5 == 0 or epoch + 1 == config.epochs:
            log(f"  epoch {epoch + 1}/{config.epochs}: loss {loss_value:.4f} ({time.perf_counter() - start:.0f} s)")
    seconds = time.perf_counter() - start
    policy.eval()
    figures = {
        "final_loss": loss_value,
        "train_seconds": seconds,
        "steps": config.epochs * steps_per_epoch,
        "seconds_per_step": seconds / (config.epochs * steps_per_epoch),
    }
    return policy, figures


def actor(policy: ImagePolicy) -> Callable[[np.ndarray], np.ndarray]:
    """``(2, H, W, 3)`` uint8 images -> 4-D action ``[dx, dy, dz, gripper]`` (gripper +1 closes)."""

    def act(images: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            out = policy(to_tensor(images[None]))[0].numpy()
        return np.concatenate([out[:3], [1.0 if out[3] > 0 else -1.0]])

    return act
