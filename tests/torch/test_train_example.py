"""The example training script (scripts/train_with_cues.py) runs end to end on CPU."""

import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch", reason="needs the torch extra: pip install 'aimbot[torch]'")

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "scripts"))
from train_with_cues import train  # noqa: E402


def test_the_example_trains_a_few_steps_with_random_cues():
    losses = train(steps=3, style="random", device="cpu", batch_size=4, size=64)
    assert len(losses) == 3 and all(loss == loss and loss < 10 for loss in losses)
