"""Calibration files in JSON and YAML, every pose form, wrist camera recomputed from the EE pose."""

import json

import numpy as np
import pytest

from aimbot.errors import InputError
from aimbot.robot.calibration import calibration_from_dict, load_calibration, pose_from_spec

from .conftest import HEIGHT, WIDTH, K


def _check(calibration, cell) -> None:
    assert calibration.names == ("left_shoulder", "right_shoulder", "wrist")
    np.testing.assert_allclose(calibration.fixed["left_shoulder"].world_from_cam, cell.world_from_left, atol=1e-9)
    np.testing.assert_allclose(calibration.fixed["right_shoulder"].world_from_cam, cell.world_from_right, atol=1e-9)
    np.testing.assert_allclose(calibration.camera("left_shoulder").K, K)
    assert calibration.kind("wrist") == "wrist" and calibration.kind("left_shoulder") == "fixed"
    wrist = calibration.camera("wrist", cell.world_from_ee)
    assert (wrist.width, wrist.height) == (WIDTH, HEIGHT)
    np.testing.assert_allclose(wrist.world_from_cam, cell.world_from_ee @ cell.ee_from_wrist, atol=1e-9)
    # The wrist camera sees the EE origin at a fixed pixel, 12 cm in front, 4 cm up (-y).
    uv, z = wrist.project(cell.world_from_ee[None, :3, 3])
    np.testing.assert_allclose(z, [0.12], atol=1e-9)
    np.testing.assert_allclose(uv[0], [K[0, 2], K[1, 2] - K[1, 1] * 0.04 / 0.12], atol=1e-6)
    # Batched: one wrist pose per frame.
    poses = np.stack([cell.world_from_ee, cell.world_from_ee])
    poses[1, 2, 3] += 0.1
    assert calibration.camera("wrist", poses).num_frames == 2


def test_json_all_pose_forms(tmp_path, cell):
    path = tmp_path / "cell.json"
    path.write_text(json.dumps(cell.calibration_dict()))
    _check(load_calibration(path), cell)


def test_yaml_file(tmp_path, cell):
    yaml = pytest.importorskip("yaml", reason="PyYAML (extra 'robot') reads YAML calibration files")
    path = tmp_path / "cell.yaml"
    path.write_text(yaml.safe_dump(json.loads(json.dumps(cell.calibration_dict()))))
    _check(load_calibration(path), cell)


def test_world_from_base_moves_base_frame_cameras(cell):
    data = cell.calibration_dict()
    data["world_from_base"] = {"xyz": [-0.56, 0.0, 0.912], "euler": [0.0, 0.0, 90.0], "degrees": True}
    calibration = calibration_from_dict(data)
    base = calibration.world_from_base
    np.testing.assert_allclose(base[:3, 0], [0, 1, 0], atol=1e-12)  # base x along world y
    np.testing.assert_allclose(
        calibration.fixed["right_shoulder"].world_from_cam, base @ cell.world_from_right, atol=1e-12
    )
    np.testing.assert_allclose(calibration.fixed["left_shoulder"].world_from_cam, cell.world_from_left, atol=1e-12)


def test_pose_forms_agree():
    from scipy.spatial.transform import Rotation

    rotation = Rotation.from_euler("xyz", [0.3, -1.1, 2.0])
    matrix = np.eye(4)
    matrix[:3, :3] = rotation.as_matrix()
    matrix[:3, 3] = [0.1, 0.2, 0.3]
    xyzw = rotation.as_quat()
    forms = [
        matrix.tolist(),
        {"matrix": matrix.tolist()},
        [0.1, 0.2, 0.3, 0.3, -1.1, 2.0],
        {"xyz": [0.1, 0.2, 0.3], "quat": xyzw.tolist(), "quat_order": "xyzw"},
        {"xyz": [0.1, 0.2, 0.3], "quat": [xyzw[3], *xyzw[:3]], "quat_order": "wxyz"},
        {"xyz": [0.1, 0.2, 0.3], "euler": np.degrees([0.3, -1.1, 2.0]).tolist(), "degrees": True},
        {"xyz": [0.1, 0.2, 0.3], "euler": rotation.as_euler("ZYX").tolist(), "axes": "ZYX"},
    ]
    for form in forms:
        np.testing.assert_allclose(pose_from_spec(form, "pose"), matrix, atol=1e-9, err_msg=str(form))


def test_errors_name_the_key(tmp_path, cell):
    data = cell.calibration_dict()
    del data["cameras"]["left_shoulder"]["world_from_cam"]["quat_order"]
    with pytest.raises(InputError, match="cameras.left_shoulder.world_from_cam.quat_order"):
        calibration_from_dict(data)
    data = cell.calibration_dict()
    data["cameras"]["wrist"]["world_from_cam"] = np.eye(4).tolist()
    with pytest.raises(InputError, match="exactly one"):
        calibration_from_dict(data)
    data = cell.calibration_dict()
    data["cameras"]["right_shoulder"]["base_from_cam"] = (2 * np.eye(4)).tolist()
    with pytest.raises(InputError, match="right_shoulder.base_from_cam"):
        calibration_from_dict(data)
    calibration = calibration_from_dict(cell.calibration_dict())
    with pytest.raises(InputError, match="world_from_ee"):
        calibration.camera("wrist")
    with pytest.raises(InputError, match="'front' is not in the calibration"):
        calibration.camera("front")
    with pytest.raises(InputError, match="does not exist"):
        load_calibration(tmp_path / "missing.json")
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        load_calibration(bad)
