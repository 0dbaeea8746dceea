"""Every style preset against its golden image (regenerate with scripts/make_golden.py after review)."""

import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from aimbot import PRESETS

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
from make_golden import CUE_GOLDEN, CUE_NAMES, GOLDEN, GOLDEN_SIZE, cue_panel, preset_panel  # noqa: E402


@pytest.mark.parametrize("name", list(PRESETS))
def test_preset_matches_golden_image(name):
    assert_matches_golden(name, preset_panel(name, *GOLDEN_SIZE), GOLDEN / f"{name}.png")


@pytest.mark.parametrize("name", CUE_NAMES)
def test_extra_cue_matches_golden_image(name):
    assert_matches_golden(name, cue_panel(name, *GOLDEN_SIZE), CUE_GOLDEN / f"{name}.png")


def assert_matches_golden(name: str, image: np.ndarray, path: Path) -> None:
    expected = np.asarray(Image.open(path).convert("RGB")).astype(int)
    actual = image.astype(int)
    assert actual.shape == expected.shape
    difference = np.abs(actual - expected).max(axis=-1)
    # Floating-point rounding may move an anti-aliased edge pixel by a level or two, never more.
    assert difference.max() <= 2 and (difference > 0).mean() < 0.001, (
        f"{name}: {(difference > 0).sum()} pixels differ (max {difference.max()}); if the change is intended, "
        "run scripts/make_golden.py and review the new images"
    )
