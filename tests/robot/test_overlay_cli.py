"""The calibration overlay and ``aimbot check-calibration``, read back with PIL."""

import argparse
import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from aimbot.errors import InputError
from aimbot.robot.calibration import calibration_from_dict
from aimbot.robot.cli import add_commands
from aimbot.robot.overlay import OverlayConfig, calibration_overlay
from aimbot.style import YELLOW

from .conftest import HEIGHT, WIDTH

BACKGROUND = 40


def _frame() -> np.ndarray:
    return np.full((HEIGHT, WIDTH, 3), BACKGROUND, dtype=np.uint8)


def _pixel(camera, point) -> tuple[int, int]:
    uv, _ = camera.project(np.asarray([point], dtype=float))
    return int(round(uv[0, 1])), int(round(uv[0, 0]))


def test_overlay_draws_ee_axes_and_table_grid(cell):
    calibration = calibration_from_dict(cell.calibration_dict())
    camera = calibration.camera("left_shoulder")
    frame = _frame()
    out = calibration_overlay(frame, camera, cell.world_from_ee)
    assert (frame == BACKGROUND).all()  # input untouched
    origin = cell.world_from_ee[:3, 3]
    assert tuple(out[_pixel(camera, origin)]) == YELLOW.as_rgb()
    # Half-way along the EE x axis (red) and y axis (green).
    for column, channel in ((0, 0), (1, 1)):
        probe = out[_pixel(camera, origin + 0.07 * cell.world_from_ee[:3, column])]
        assert probe[channel] > 150 and probe[channel] == probe.max(), (column, probe)
    # Grid: the centre is under the EE snapped to 0.1 m; the line y = 0 is red-tinted, others gray.
    center = np.round(origin[:2] / 0.1) * 0.1
    on_axis = out[_pixel(camera, [center[0] + 0.25, 0.0, 0.0])]
    assert on_axis[0] > on_axis[1] + 40
    gray = out[_pixel(camera, [center[0] - 0.1, center[1] - 0.15, 0.0])]
    assert gray.min() > BACKGROUND + 30 and np.ptp(gray) < 10
    # Above the grid's far edge (the top rows see beyond its 0.5 m half extent) nothing is drawn.
    assert (out[:3] == BACKGROUND).all()
    # A wrong table height moves the grid.
    moved = calibration_overlay(frame, camera, cell.world_from_ee, OverlayConfig(table_z=0.1))
    assert not np.array_equal(moved, out)


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="aimbot")
    add_commands(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["check-calibration", *argv])
    return args.func(args)


def test_check_calibration_command(tmp_path, cell, capsys):
    calib_path = tmp_path / "cell.json"
    calib_path.write_text(json.dumps(cell.calibration_dict()))
    image_path = tmp_path / "frame.png"
    Image.fromarray(_frame()).save(image_path)
    out_pose = tmp_path / "pose.png"
    pose = [f"{x:.12f}" for x in cell.world_from_ee.reshape(-1)]
    base = [str(image_path), "--calibration", str(calib_path), "--camera", "right_shoulder"]
    assert _run([*base, "--ee-pose", *pose, "--out", str(out_pose)]) == 0
    assert "end-effector at pixel" in capsys.readouterr().out
    calibration = calibration_from_dict(cell.calibration_dict())
    expected = calibration_overlay(_frame(), calibration.camera("right_shoulder"), cell.world_from_ee)
    np.testing.assert_array_equal(np.asarray(Image.open(out_pose)), expected)
    # The same pose from the joint angles (Panda kinematics), and as xyz + quaternion.
    out_joints = tmp_path / "joints.png"
    assert _run([*base, "--joints", *map(str, cell.joints), "--out", str(out_joints)]) == 0
    np.testing.assert_array_equal(np.asarray(Image.open(out_joints)), expected)
    from scipy.spatial.transform import Rotation

    quat = Rotation.from_matrix(cell.world_from_ee[:3, :3]).as_quat()
    seven = [f"{x:.12f}" for x in (*cell.world_from_ee[:3, 3], *quat)]
    out_quat = tmp_path / "quat.png"
    assert _run([*base, "--ee-pose", *seven, "--quat-order", "xyzw", "--out", str(out_quat)]) == 0
    got = np.asarray(Image.open(out_quat)).astype(int)
    assert np.abs(got - expected).max() <= 2  # quaternion round trip: sub-pixel differences only
    # The wrist camera follows the pose.
    out_wrist = tmp_path / "wrist.png"
    wrist = [str(image_path), "--calibration", str(calib_path), "--camera", "wrist"]
    assert _run([*wrist, "--ee-pose", *pose, "--out", str(out_wrist)]) == 0
    assert not (np.asarray(Image.open(out_wrist)) == BACKGROUND).all()


def test_check_calibration_errors(tmp_path, cell):
    calib_path = tmp_path / "cell.json"
    calib_path.write_text(json.dumps(cell.calibration_dict()))
    image_path = tmp_path / "small.png"
    Image.fromarray(np.zeros((10, 10, 3), np.uint8)).save(image_path)
    argv = [str(image_path), "--calibration", str(calib_path), "--ee-pose", "0", "0", "0", "0", "0", "0"]
    with pytest.raises(InputError, match="'front' is not in the calibration"):
        _run([*argv, "--camera", "front", "--out", str(tmp_path / "o.png")])
    with pytest.raises(InputError, match="calibrated resolution"):
        _run([*argv, "--camera", "left_shoulder", "--out", str(tmp_path / "o.png")])
    with pytest.raises(InputError, match="16 .row-major 4x4., 7"):
        _run([*argv[:3], "--ee-pose", "1", "2", "--camera", "wrist", "--out", "x.png"])
    with pytest.raises(SystemExit):
        _run([str(image_path), "--calibration", str(calib_path), "--camera", "wrist", "--out", "x.png"])


def test_aimbot_entry_point(tmp_path, cell):
    """Through the ``aimbot`` command itself (a subprocess): output file and exit code 2 on bad input."""
    calib_path = tmp_path / "cell.json"
    calib_path.write_text(json.dumps(cell.calibration_dict()))
    image_path = tmp_path / "frame.png"
    Image.fromarray(_frame()).save(image_path)
    out = tmp_path / "overlay.png"
    base = [sys.executable, "-m", "aimbot.cli", "check-calibration", str(image_path), "--calibration",
            str(calib_path), "--joints", *map(str, cell.joints), "--out", str(out)]  # fmt: skip
    done = subprocess.run([*base, "--camera", "left_shoulder"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert np.asarray(Image.open(out)).shape == (HEIGHT, WIDTH, 3)
    failed = subprocess.run([*base, "--camera", "front"], capture_output=True, text=True, timeout=120)
    assert failed.returncode == 2 and "'front' is not in the calibration" in failed.stderr
