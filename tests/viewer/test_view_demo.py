"""``aimbot demo --view``: the scripted robosuite run logged to an .rrd beside the video, read back with rerun's own
reader. The cue is drawn again from what the recording holds (raw image, depth, the frustum's K and pose, the
end-effector pose and gripper state): it lands on the recorded augmented image, so the recording's geometry is the
one the cue was drawn with."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import aimbot
from aimbot.cli import main as aimbot_main

pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")
pytest.importorskip("av", reason="PyAV (aimbot[sim]) is not installed")
pytest.importorskip("rerun", reason="rerun-sdk is needed by aimbot demo --view (pip install aimbot[view])")

from .rrd import read_rrd  # noqa: E402

W, H, STEPS = 64, 48, 12


def test_demo_view_writes_a_recording_that_redraws_the_cue(tmp_path: Path, capsys) -> None:
    args = ["demo", "--view", "--width", str(W), "--height", str(H), "--steps", str(STEPS), "--out", str(tmp_path)]
    assert aimbot_main([*args, "--no-progress"]) == 0
    out = tmp_path / "lift_default.rrd"
    assert capsys.readouterr().out.strip().splitlines()[-1] == f"wrote {out} (open it with: rerun {out})"
    rrd = read_rrd(out)
    base = "/world/cameras/agentview/image"
    assert rrd.frames(f"{base}/augmented") == list(range(STEPS + 1))  # frame 0 before the first step
    raw, augmented = rrd.images(f"{base}/raw"), rrd.images(f"{base}/augmented")
    depth, meter = rrd.depth(f"{base}/depth")
    assert raw.shape == augmented.shape == (STEPS + 1, H, W, 3) and depth.shape == (STEPS + 1, H, W) and meter == 1
    assert depth.dtype == np.float32 and 0.1 < float(np.median(depth)) < 5.0  # metres
    K, resolution = rrd.pinhole(base)
    translation, rotation = rrd.transform("/world/cameras/agentview", static=True)
    world_from_cam = np.eye(4)
    world_from_cam[:3, :3], world_from_cam[:3, 3] = rotation, translation
    camera = aimbot.Camera.from_world_from_cam(K - [[0, 0, 0.5], [0, 0, 0.5], [0, 0, 0]], world_from_cam, W, H)
    positions = rrd.points("/world/end_effector/position")
    rotations = np.stack([np.asarray(v[0]).reshape(3, 3).T for v in rrd.values("/world/end_effector/pose",
                                                                                "Transform3D:mat3x3")])  # fmt: skip
    is_open = np.array(rrd.scalars("/gripper/open")) > 0.5
    assert is_open[0]  # the script starts with the gripper open
    ee = aimbot.EndEffector.from_rotation_matrix(positions, rotations, is_open)
    redrawn = aimbot.render_batch(raw, depth, camera, ee, kind="fixed", style="default")
    cue = np.any(augmented != raw, axis=-1)
    assert cue.any(axis=(1, 2)).all()  # the shooting line is on every frame
    # float32 in the recording vs float64 in the run could move a pixel at the line's ends
    assert np.any(redrawn != augmented, axis=-1).mean() < 0.0005  # 0 here; K without the +0.5: 0.007
    wrist = rrd.per_frame_transforms("/world/cameras/robot0_eye_in_hand")
    assert wrist.shape == (STEPS + 1, 3) and np.ptp(wrist, axis=0).max() > 0.01  # the wrist camera moves
    assert "drawn by aimbot demo with style 'default'" in rrd.text("/description")
