"""Small CNN policies on CPU torch: an ACT-style action-chunk behaviour-cloning policy (two camera images in, the
next ``chunk`` 4-D actions out, EMA weights, temporal ensembling at run time) and the cue-readability probe (the same
encoder with a linear head regressing offsets)."""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn


@dataclass(frozen=True)
class TrainConfig:
    """Behaviour-cloning settings (``config.toml``'s ``[train]``).

    Attributes:
        steps: gradient steps.
        batch_size: frames per step.
        lr: AdamW peak learning rate (linear warm-up over ``WARMUP_STEPS``, then cosine decay to 0).
        weight_decay: AdamW weight decay.
        chunk: actions predicted per frame (the frame's and the next ``chunk - 1``).
        ensemble_decay: temporal-ensembling weight ``exp(-m i)`` of a step's predictions, ``i = 0`` the oldest.
        ema_decay: decay of the exponential moving average of the weights (the weights evaluated).
        shift_px: random-shift augmentation (pad by this many pixels, crop back), per image.
        gripper_weight: weight of the gripper's binary cross-entropy next to the translation's MSE.
        log_every: steps between two points of the recorded training-loss curve.
    """

    steps: int = 3000
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 1e-4
    chunk: int = 8
    ensemble_decay: float = 0.1
    ema_decay: float = 0.998
    shift_px: int = 4
    gripper_weight: float = 0.5
    log_every: int = 50


WARMUP_STEPS = 100


class ViewEncoder(nn.Module):
    """Conv encoder of one ``(B, 3, H, W)`` image to a 128-D feature: four stride-2 3x3 convolutions (sized for a
    loaded CPU); the flattened map keeps where things are."""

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


class TwoViewEncoder(nn.Module):
    """One :class:`ViewEncoder` per camera; ``(B, 2, 3, H, W)`` float in [0, 1] -> ``(B, 256)``."""

    features = 256

    def __init__(self, size: int) -> None:
        super().__init__()
        self.fixed = ViewEncoder(size)
        self.wrist = ViewEncoder(size)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.fixed(images[:, 0]), self.wrist(images[:, 1])], dim=1)


class ChunkPolicy(nn.Module):
    """Images of the fixed and the wrist camera -> ``(B, chunk, 4)``: per future step a translation (tanh, action
    units) and a gripper logit (> 0 closes)."""

    def __init__(self, size: int, chunk: int) -> None:
        super().__init__()
        self.chunk = chunk
        self.encoder = TwoViewEncoder(size)
        self.head = nn.Sequential(nn.Linear(TwoViewEncoder.features, 256), nn.ReLU(), nn.Linear(256, 4 * chunk))

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        out = self.head(self.encoder(images)).reshape(-1, self.chunk, 4)
        return torch.cat([torch.tanh(out[..., :3]), out[..., 3:]], dim=-1)


class Probe(nn.Module):
    """The policy's encoder with a linear head: ``(B, 2, 3, H, W)`` -> ``(B, outputs)``."""

    def __init__(self, size: int, outputs: int) -> None:
        super().__init__()
        self.encoder = TwoViewEncoder(size)
        self.head = nn.Linear(TwoViewEncoder.features, outputs)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoder(images))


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


def chunk_labels(actions: np.ndarray, episode: np.ndarray, chunk: int) -> tuple[np.ndarray, np.ndarray]:
    """Per frame the expert's actions of that and the next ``chunk - 1`` frames of its episode: ``(N, chunk, 4)``
    float32, and ``(N, chunk)`` bool, False where the episode had ended (those entries repeat its last action and
    are left out of the loss, as ACT does)."""
    n = len(actions)
    index = np.arange(n)[:, None] + np.arange(chunk)[None, :]
    clipped = np.minimum(index, n - 1)
    valid = (index < n) & (episode[clipped] == episode[:, None])
    # Past the episode's end: its last frame (the last valid index of each row).
    last = np.where(valid, clipped, -1).max(axis=1)
    filled = np.where(valid, clipped, last[:, None])
    return np.asarray(actions, dtype=np.float32)[filled], valid


class EMA:
    """Exponential moving average of a module's parameters and buffers (warm-up: the decay grows from 0.9 to its
    value as ``(1 + t) / (10 + t)``)."""

    def __init__(self, module: nn.Module, decay: float) -> None:
        self.module = copy.deepcopy(module).eval()
        self.decay = decay
        self.updates = 0
        for p in self.module.parameters():
            p.requires_grad_(False)

    @torch.no_grad()
    def update(self, module: nn.Module) -> None:
        self.updates += 1
        decay = min(self.decay, (1 + self.updates) / (10 + self.updates))
        for mine, theirs in zip(self.module.state_dict().values(), module.state_dict().values(), strict=True):
            if mine.dtype.is_floating_point:
                mine.mul_(decay).add_(theirs.detach(), alpha=1 - decay)
            else:
                mine.copy_(theirs)


def warmup_cosine(optimiser: torch.optim.Optimizer, steps: int) -> torch.optim.lr_scheduler.LambdaLR:
    """Linear warm-up over ``WARMUP_STEPS`` (or a tenth of a shorter run), then cosine decay to 0 at ``steps``."""
    warmup = max(1, min(WARMUP_STEPS, steps // 10))

    def factor(step: int) -> float:
        if step < warmup:
            return (step + 1) / warmup
        return 0.5 * (1 + math.cos(math.pi * min(1.0, (step - warmup) / max(1, steps - warmup))))

    return torch.optim.lr_scheduler.LambdaLR(optimiser, factor)


def train_policy(
    images: np.ndarray,
    actions: np.ndarray,
    episode: np.ndarray,
    config: TrainConfig,
    seed: int,
    log: Callable[[str], None] = print,
) -> tuple[ChunkPolicy, dict[str, object]]:
    """Train a :class:`ChunkPolicy` on ``(N, 2, H, W, 3)`` uint8 images, ``(N, 4)`` expert actions (translation in
    [-1, 1], gripper -1/+1) and ``(N,)`` episode indices (frames of an episode consecutive, in time order).
    Returns the EMA policy (eval mode) and its training figures, the loss curve included."""
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    policy = ChunkPolicy(images.shape[2], config.chunk)
    ema = EMA(policy, config.ema_decay)
    optimiser = torch.optim.AdamW(policy.parameters(), lr=config.lr, weight_decay=config.weight_decay)
    schedule = warmup_cosine(optimiser, config.steps)
    labels, valid = chunk_labels(actions, episode, config.chunk)
    targets, mask = torch.from_numpy(labels), torch.from_numpy(valid).float()
    n = len(actions)
    start = time.perf_counter()
    curve: list[tuple[int, float]] = []
    window: list[float] = []
    order = torch.randperm(n, generator=generator)
    cursor = 0
    for step in range(config.steps):
        if cursor + config.batch_size > n:
            order, cursor = torch.randperm(n, generator=generator), 0
        index = order[cursor : cursor + config.batch_size]
        cursor += config.batch_size
        batch = random_shift(to_tensor(images[index.numpy()]), config.shift_px, generator)
        out = policy(batch)
        target, weight = targets[index], mask[index]
        translation = ((out[..., :3] - target[..., :3]) ** 2).mean(dim=-1)
        gripper = nn.functional.binary_cross_entropy_with_logits(
            out[..., 3], (target[..., 3] > 0).float(), reduction="none"
        )
        loss = ((translation + config.gripper_weight * gripper) * weight).sum() / weight.sum()
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
        ema.update(policy)
        window.append(float(loss.detach()))
        if (step + 1) % config.log_every == 0 or step + 1 == config.steps:
            curve.append((step + 1, float(np.mean(window))))
            window = []
            if len(curve) % 10 == 0 or step + 1 == config.steps:
                log(f"  step {step + 1}/{config.steps}: loss {curve[-1][1]:.4f} ({time.perf_counter() - start:.0f} s)")
    seconds = time.perf_counter() - start
    tail = [loss for _, loss in curve[-max(1, len(curve) // 10) :]]
    figures: dict[str, object] = {
        "final_loss": float(np.mean(tail)),
        "loss_curve": curve,
        "train_seconds": seconds,
        "steps": config.steps,
        "seconds_per_step": seconds / config.steps,
    }
    return ema.module, figures


class EnsembleActor:
    """ACT's temporal ensembling: at step t every prediction made for t by the last ``chunk`` calls is averaged
    with weights ``exp(-m i)`` (``i = 0`` the oldest); the gripper closes when the weighted mean probability of
    closing exceeds 1/2. ``reset()`` at each episode; ``actor(images)`` with ``(2, H, W, 3)`` uint8 images returns
    the 4-D action ``[dx, dy, dz, gripper]`` (gripper +1 closes)."""

    def __init__(self, policy: ChunkPolicy, ensemble_decay: float) -> None:
        self.policy = policy.eval()
        self.decay = ensemble_decay
        self.predictions: list[np.ndarray] = []

    def reset(self) -> None:
        self.predictions = []

    def __call__(self, images: np.ndarray) -> np.ndarray:
        with torch.inference_mode():
            out = self.policy(to_tensor(images[None]))[0].numpy().astype(np.float64)
        chunk = self.policy.chunk
        self.predictions = [*self.predictions[-(chunk - 1) :], out] if chunk > 1 else [out]
        # The prediction made i calls ago holds the action for now at row i; the oldest first.
        rows = np.stack([p[len(self.predictions) - 1 - k] for k, p in enumerate(self.predictions)])
        weights = np.exp(-self.decay * np.arange(len(rows)))
        weights /= weights.sum()
        translation = weights @ rows[:, :3]
        close = weights @ (1.0 / (1.0 + np.exp(-rows[:, 3])))
        return np.concatenate([translation, [1.0 if close > 0.5 else -1.0]])


def train_probe(
    images: np.ndarray,
    targets: np.ndarray,
    mask: np.ndarray,
    steps: int,
    batch_size: int,
    lr: float,
    shift_px: int,
    seed: int,
    log: Callable[[str], None] = print,
) -> tuple[Probe, dict[str, object]]:
    """Train a :class:`Probe` (the policy's encoder, from scratch, with a linear head) to regress ``(N, D)``
    ``targets`` from ``(N, 2, H, W, 3)`` uint8 images; ``(N, D)`` bool ``mask`` says which target entries each
    frame supervises (masked mean squared error). Returns the probe (eval mode) and its training figures."""
    torch.manual_seed(seed)
    generator = torch.Generator().manual_seed(seed)
    probe = Probe(images.shape[2], targets.shape[1])
    optimiser = torch.optim.AdamW(probe.parameters(), lr=lr, weight_decay=1e-4)
    schedule = warmup_cosine(optimiser, steps)
    target_t, mask_t = torch.from_numpy(np.asarray(targets, np.float32)), torch.from_numpy(mask).float()
    n = len(targets)
    start = time.perf_counter()
    losses: list[float] = []
    for _ in range(steps):
        index = torch.randint(0, n, (batch_size,), generator=generator)
        out = probe(random_shift(to_tensor(images[index.numpy()]), shift_px, generator))
        weight = mask_t[index]
        loss = (((out - target_t[index]) ** 2) * weight).sum() / weight.sum().clamp(min=1.0)
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
        losses.append(float(loss.detach()))
    seconds = time.perf_counter() - start
    probe.eval()
    log(f"  probe: {steps} steps, last-tenth loss {np.mean(losses[-max(1, steps // 10) :]):.4f} ({seconds:.0f} s)")
    return probe, {
        "train_seconds": seconds,
        "steps": steps,
        "loss_curve_tail": float(np.mean(losses[-max(1, steps // 10) :])),
    }


def predict(model: nn.Module, images: np.ndarray, batch_size: int = 256) -> np.ndarray:
    """``model`` on ``(N, 2, H, W, 3)`` uint8 images in batches, no augmentation: ``(N, ...)`` float64."""
    outs = []
    with torch.inference_mode():
        for i in range(0, len(images), batch_size):
            outs.append(model(to_tensor(images[i : i + batch_size])).numpy())
    return np.concatenate(outs).astype(np.float64)
