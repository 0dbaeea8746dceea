"""scripts/train_lerobot_with_cues.py trains on a drawable dataset read by LeRobot's own LeRobotDataset.

The dataset is written here with aimbot's LeRobot writer (v3.0): the synthetic scene's fixed and wrist
cameras, RGB as mp4, depth as float32 TIFF images, ``K`` / ``cam_from_world`` / ``ee_from_cam`` and the
end-effector state as numeric features. The example then runs in LeRobot 0.4's isolated environment
(LeRobot pins torch < 2.11) with aimbot's source on the path, offline.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch", reason="needs the torch extra: pip install 'aimbot[torch]'")
pytest.importorskip("pyarrow", reason="pyarrow is needed for LeRobot datasets (pip install aimbot[datasets])")
pytest.importorskip("av", reason="PyAV is needed for LeRobot videos (pip install aimbot[datasets])")

from aimbot.datasets.episode import Episode  # noqa: E402
from aimbot.datasets.lerobot import LeRobotFormat, LeRobotWriter  # noqa: E402
from aimbot.torch.synthetic import FRONT, WRIST, SyntheticFrames  # noqa: E402

SCRIPT = Path(__file__).resolve().parents[2] / "scripts/train_lerobot_with_cues.py"
SIZE, LENGTHS = 64, (10, 8)


def make_drawable_dataset(root: Path) -> None:
    """Two episodes of the synthetic scene, with every feature the example's default keys name."""
    frames = SyntheticFrames(length=sum(LENGTHS), width=SIZE, height=SIZE)
    writer = LeRobotWriter(
        root,
        LeRobotFormat(version="v3.0", fps=10, depth="image"),
        depth_keys=[FRONT + "_depth", WRIST + "_depth"],
    )
    first = 0
    for index, length in enumerate(LENGTHS):
        samples = [frames[i] for i in range(first, first + length)]
        first += length
        columns: dict[str, np.ndarray] = {}
        for key in samples[0]:
            values = torch.stack([s[key] for s in samples]).numpy()
            if key in (FRONT, WRIST):
                values = np.round(values.transpose(0, 2, 3, 1) * 255).astype(np.uint8)
            elif key.endswith("_depth"):
                values = np.where(np.isfinite(values[:, 0]), values[:, 0], 0.0).astype(np.float32)  # 0: no surface
            elif key == "index":
                continue  # LeRobot's own
            columns[key] = values
        state = columns["observation.state"]
        columns["action"] = np.concatenate([np.diff(state[:, :3], axis=0, append=state[-1:, :3]), state[:, 7:]], 1)
        writer.write_episode(Episode(index=index, columns=columns, task="reach the box"))
    writer.finalize({})


def test_the_lerobot_example_trains_a_few_steps_on_lerobots_own_dataset(tmp_path, run_in_lerobot):
    root = tmp_path / "drawable"
    make_drawable_dataset(root)
    out = tmp_path / "losses.json"
    run_in_lerobot(
        [
            str(SCRIPT),
            str(root),
            "--steps",
            "3",
            "--style",
            "random",
            "--rotation-format",
            "quat_xyzw",
            "--device",
            "cpu",
            "--json",
            str(out),
        ]
    )
    result = json.loads(out.read_text())
    assert result["torch"].startswith("2.7"), result["torch"]  # LeRobot's torch, not aimbot's venv's
    assert len(result["losses"]) == 3 and all(np.isfinite(result["losses"]))
    assert result["drawn_pixels"] > 20  # the cues changed the first batch's images (random: some may leave the view)


def test_draw_cues_is_a_lerobot_processor_step(run_in_lerobot):
    run = run_in_lerobot([str(Path(__file__).with_name("lerobot_step_check.py"))])
    assert run.stdout.startswith("ok"), run.stdout
