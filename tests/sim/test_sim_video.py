"""Video and contact-sheet writers, read back with PyAV and Pillow."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from aimbot.errors import InputError
from aimbot.sim.video import VideoWriter, tile, write_png, write_video

av = pytest.importorskip("av", reason="PyAV (aimbot[sim]) is not installed")


# Holds on robosuite 1.4 (LIBERO's, in .venv-libero) and 1.5: runs in both environments.
pytestmark = pytest.mark.sim_both


def test_video_round_trip_with_odd_size(tmp_path: Path) -> None:
    rng = np.random.default_rng(0)
    frames = [np.full((33, 47, 3), 20 * i, np.uint8) for i in range(6)]
    frames[3] = rng.integers(0, 255, (33, 47, 3), dtype=np.uint8)
    assert write_video(tmp_path / "v.mp4", frames, fps=10) == 6
    with av.open(str(tmp_path / "v.mp4")) as container:
        decoded = [f.to_ndarray(format="rgb24") for f in container.decode(video=0)]
    assert len(decoded) == 6
    assert decoded[0].shape == (34, 48, 3)  # padded to even size for yuv420p
    assert abs(int(decoded[5][:33, :47].mean()) - 100) <= 3


def test_video_rejects_changing_size(tmp_path: Path) -> None:
    with VideoWriter(tmp_path / "v.mp4") as writer:
        writer.write(np.zeros((8, 8, 3), np.uint8))
        with pytest.raises(InputError, match="frame"):
            writer.write(np.zeros((8, 10, 3), np.uint8))


def test_tile_and_png(tmp_path: Path) -> None:
    a = np.full((4, 3, 3), 10, np.uint8)
    b = np.full((4, 5, 3), 200, np.uint8)
    grid = tile([[a, b], [b]], gap=1)
    assert grid.shape == (4 + 1 + 4, 3 + 1 + 5, 3)
    assert (grid[:4, 4:] == 200).all() and (grid[5:, 5:] == 0).all()
    from PIL import Image

    assert np.array_equal(np.asarray(Image.open(write_png(tmp_path / "g.png", grid))), grid)
    with pytest.raises(InputError, match=r"rows\[0\]\[1\]"):
        tile([[a, np.zeros((5, 3, 3), np.uint8)]])
