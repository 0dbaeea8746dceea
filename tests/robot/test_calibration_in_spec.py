"""A dataset spec reads the project's own calibration file as check-calibration does: every form, one parser."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

from aimbot.cli import main
from aimbot.datasets.episode import Episode, FeatureInfo
from aimbot.datasets.spec import SpecError, check_spec, episode_inputs, load_spec
from aimbot.robot.calibration import load_calibration

from .conftest import HEIGHT, WIDTH, K

FRAMES = 2


def pose_forms(pose: np.ndarray) -> dict[str, object]:
    """The eight ways a calibration file may write the rigid transform ``pose`` (docs/robot.md)."""
    from scipy.spatial.transform import Rotation

    rotation, xyz = Rotation.from_matrix(pose[:3, :3]), pose[:3, 3].tolist()
    xyzw = rotation.as_quat().tolist()
    return {
        "4x4": pose.tolist(),
        "matrix": {"matrix": pose.tolist()},
        "droid_6_numbers": [*xyz, *rotation.as_euler("xyz").tolist()],
        "quat_xyzw": {"xyz": xyz, "quat": xyzw, "quat_order": "xyzw"},
        "quat_wxyz": {"xyz": xyz, "quat": [xyzw[3], *xyzw[:3]], "quat_order": "wxyz"},
        "euler": {"xyz": xyz, "euler": rotation.as_euler("xyz").tolist()},
        "euler_intrinsic_axes": {"xyz": xyz, "euler": rotation.as_euler("ZYX").tolist(), "axes": "ZYX"},
        "euler_degrees": {"xyz": xyz, "euler": rotation.as_euler("xyz", degrees=True).tolist(), "degrees": True},
    }


INTRINSICS_FORMS = {
    "K": {"K": K.tolist(), "width": WIDTH, "height": HEIGHT},
    "fx_cx": {"fx": K[0, 0], "fy": K[1, 1], "cx": K[0, 2], "cy": K[1, 2], "width": WIDTH, "height": HEIGHT},
    "fx_ppx": {"fx": K[0, 0], "fy": K[1, 1], "ppx": K[0, 2], "ppy": K[1, 2], "width": WIDTH, "height": HEIGHT},
}
POSE_FORMS = tuple(pose_forms(np.eye(4)))
WORLD_FROM_BASE = np.array([[0.0, -1.0, 0.0, -0.56], [1.0, 0.0, 0.0, 0.1], [0.0, 0.0, 1.0, 0.912], [0, 0, 0, 1]])

SPEC = """
[cameras.front]
rgb = "front_rgb"
depth = "depth"
K = "file:cell.json#cameras.front.intrinsics"
world_from_cam = "file:cell.json#cameras.front.world_from_cam"

[cameras.side]
rgb = "side_rgb"
depth = "depth"
K = "file:cell.json#cameras.side.intrinsics"
world_from_cam = "file:cell.json#cameras.side.base_from_cam"

[cameras.wrist]
rgb = "wrist_rgb"
depth = "depth"
kind = "wrist"
K = "file:cell.json#cameras.wrist.intrinsics"
ee_from_cam = "file:cell.json#cameras.wrist.ee_from_cam"

[end_effector]
pose = "ee_pose"

[gripper]
key = "gripper"

[actions]
key = "actions"
kind = "absolute"
world_from_base = "file:cell.json#world_from_base"
"""


def write_cell(folder, cell, pose_form: str, intrinsics_form: str) -> None:
    """cell.json with every pose (and world_from_base) in ``pose_form``, every camera's intrinsics in
    ``intrinsics_form``: a fixed camera in the world, one in the base frame, a wrist camera."""
    intrinsics = INTRINSICS_FORMS[intrinsics_form]
    base_from_side = np.linalg.inv(WORLD_FROM_BASE) @ cell.world_from_right
    data = {
        "world_from_base": pose_forms(WORLD_FROM_BASE)[pose_form],
        "cameras": {
            "front": {"intrinsics": intrinsics, "world_from_cam": pose_forms(cell.world_from_left)[pose_form]},
            "side": {"intrinsics": intrinsics, "base_from_cam": pose_forms(base_from_side)[pose_form]},
            "wrist": {"intrinsics": intrinsics, "ee_from_cam": pose_forms(cell.ee_from_wrist)[pose_form]},
        },
    }
    (folder / "cell.json").write_text(json.dumps(data))
    (folder / "spec.toml").write_text(SPEC)


def episode(cell) -> Episode:
    image = np.zeros((FRAMES, HEIGHT, WIDTH, 3), np.uint8)
    return Episode(0, {
        "front_rgb": image, "side_rgb": image, "wrist_rgb": image,
        "depth": np.ones((FRAMES, HEIGHT, WIDTH), np.float32),
        "ee_pose": np.broadcast_to(cell.world_from_ee, (FRAMES, 4, 4)).copy(),
        "gripper": np.ones((FRAMES, 1)), "actions": np.zeros((FRAMES, 7)),
    })  # fmt: skip


def check_calibration_pixel(folder, camera: str, world_from_ee: np.ndarray, monkeypatch, capsys) -> np.ndarray:
    """The end-effector pixel ``aimbot check-calibration`` reports for ``camera`` of folder/cell.json."""
    from PIL import Image

    Image.fromarray(np.zeros((HEIGHT, WIDTH, 3), np.uint8)).save(folder / "frame.png")
    monkeypatch.chdir(folder)
    pose = [f"{x:.15f}" for x in world_from_ee.reshape(-1)]
    argv = ["check-calibration", "frame.png", "--calibration", "cell.json", "--camera", camera, "--ee-frame", "world",
            "--ee-pose", *pose, "--out", f"overlay_{camera}.png"]  # fmt: skip
    assert main(argv) == 0
    found = re.search(r"end-effector at pixel \(([-\d.]+), ([-\d.]+)\)", capsys.readouterr().out)
    assert found is not None
    return np.array([float(found[1]), float(found[2])])


@pytest.mark.parametrize(
    ("pose_form", "intrinsics_form"),
    [(form, tuple(INTRINSICS_FORMS)[i % len(INTRINSICS_FORMS)]) for i, form in enumerate(POSE_FORMS)],
)
def test_every_calibration_form_means_the_same_in_a_spec_and_in_check_calibration(
    tmp_path, cell, pose_form, intrinsics_form, monkeypatch, capsys
) -> None:
    write_cell(tmp_path, cell, pose_form, intrinsics_form)
    spec = load_spec(tmp_path / "spec.toml")
    data = episode(cell)
    features = {key: FeatureInfo(str(v.dtype), v.shape[1:], "image" if key.endswith("rgb") else "numeric")
                for key, v in data.columns.items()}  # fmt: skip
    assert check_spec(spec, features) == []
    cameras, ee = episode_inputs(spec, data)
    calibration = load_calibration(tmp_path / "cell.json")  # what check-calibration reads
    np.testing.assert_allclose(calibration.world_from_base, WORLD_FROM_BASE, atol=1e-9)
    np.testing.assert_array_equal(spec.actions.world_from_base, calibration.world_from_base)
    truth = {"front": cell.world_from_left, "side": cell.world_from_right,
             "wrist": cell.world_from_ee @ cell.ee_from_wrist}  # fmt: skip
    for name, inputs in cameras.items():
        expected = calibration.camera(name, cell.world_from_ee)
        np.testing.assert_array_equal(inputs.camera.K, expected.K)
        world_from_cam = inputs.camera.world_from_cam
        np.testing.assert_allclose(world_from_cam[0] if world_from_cam.ndim == 3 else world_from_cam,
                                   expected.world_from_cam, atol=1e-12)  # fmt: skip
        np.testing.assert_allclose(expected.world_from_cam, truth[name], atol=1e-9)
        frame_camera = expected if inputs.camera.num_frames is None else inputs.camera
        uv = frame_camera.project(cell.world_from_ee[None, :3, 3])[0].reshape(-1, 2)[0]
        reported = check_calibration_pixel(tmp_path, name, cell.world_from_ee, monkeypatch, capsys)
        np.testing.assert_allclose(reported, uv, atol=0.05)  # printed with one decimal
    assert inputs.kind == "wrist" and ee.num_frames == FRAMES


def test_intrinsics_for_another_image_size_are_a_problem(tmp_path, cell) -> None:
    write_cell(tmp_path, cell, "4x4", "K")
    spec = load_spec(tmp_path / "spec.toml")
    data = episode(cell)
    features = {key: FeatureInfo(str(v.dtype), v.shape[1:], "image" if key.endswith("rgb") else "numeric")
                for key, v in data.columns.items()}  # fmt: skip
    features["front_rgb"] = FeatureInfo("uint8", (HEIGHT // 2, WIDTH // 2, 3), "image")
    assert check_spec(spec, features)[0] == (
        f"cameras.front.K: the intrinsics are for {WIDTH}x{HEIGHT} images, but rgb 'front_rgb' is "
        f"{WIDTH // 2}x{HEIGHT // 2}; scale them to the stored images (or point at the matching calibration)"
    )


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (("cameras.front.world_from_cam", "cameras.front.intrinsics"),
         "cell.json's cameras.front.intrinsics is not a value for world_from_cam; write K = "),
        (("cameras.side.base_from_cam", "cameras.side.world_from_cam"),
         "cell.json's camera 'side' has no 'world_from_cam' (it has intrinsics, base_from_cam)"),
        (("cameras.wrist.ee_from_cam", "cameras.wrst.ee_from_cam"),
         "cell.json cameras.wrst: unknown key; did you mean 'wrist'?"),
        (('world_from_cam = "file:cell.json#cameras.front.world_from_cam"',
          'cam_from_world = "file:cell.json#cameras.front.world_from_cam"'),
         "cameras.front.world_from_cam is not a value for cam_from_world; write world_from_cam = "),
    ],
    ids=["pose-from-intrinsics", "missing-item", "camera-typo", "inverse-named"],
)  # fmt: skip
def test_a_reference_the_file_cannot_answer_is_an_error(tmp_path, cell, change, message) -> None:
    write_cell(tmp_path, cell, "quat_wxyz", "fx_cx")
    (tmp_path / "spec.toml").write_text(SPEC.replace(*change))
    with pytest.raises(SpecError) as caught:
        load_spec(tmp_path / "spec.toml")
    assert message in str(caught.value)


def test_a_broken_calibration_file_is_an_error_naming_the_spec_entry(tmp_path, cell) -> None:
    write_cell(tmp_path, cell, "euler", "K")
    (tmp_path / "cell.json").write_text('{"cameras": {"front": ')
    with pytest.raises(SpecError, match=r"spec.toml: cameras.front.K: cell.json is not valid JSON"):
        load_spec(tmp_path / "spec.toml")
    write_cell(tmp_path, cell, "euler", "K")
    data = json.loads((tmp_path / "cell.json").read_text())
    data["cameras"]["side"]["base_from_cam"]["quat_order"] = "wxyz"  # beside "euler": not of that form
    (tmp_path / "cell.json").write_text(json.dumps(data))
    with pytest.raises(SpecError, match=r"cell.json: cameras.side.base_from_cam.quat_order: unknown key"):
        load_spec(tmp_path / "spec.toml")
