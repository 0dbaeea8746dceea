"""Every ``aimbot`` error path keeps the promise: one line ``aimbot <command>: error: <argument>: <problem>;
<fix>`` on stderr, exit code 2, no traceback, and nothing written or left behind.

Table-driven: each scenario is a command line over a folder of good and broken input files; the folder's
contents (names, sizes, modification times) must be the same after the command as before.
"""

from __future__ import annotations

import json
import pickle
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from aimbot.cli import main
from aimbot.synthetic import Scene, fixed_camera, gripper_pose

h5py = pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")

from aimbot.datasets.episode import Episode  # noqa: E402
from aimbot.datasets.hdf5 import Hdf5Writer  # noqa: E402
from aimbot.datasets.regenerate import RegenerateConfig, regenerated_spec  # noqa: E402

W, H = 40, 30
PROMISE = re.compile(r"^aimbot (?P<command>[\w-]+): error: (?P<argument>[^\s;]+): (?P<problem>.+); (?P<fix>.+)$")
LONG = "x" * 300


def _write_json(path: Path, data: object) -> None:
    path.write_text(json.dumps(data))


@pytest.fixture(scope="module")
def inputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A folder of good inputs (rgb.png, depth.npy, camera.json, ee.json, cell.json, demo.hdf5, spec.toml)
    and broken variants of each."""
    root = tmp_path_factory.mktemp("inputs")
    camera = fixed_camera(W, H)
    rgb, depth = Scene().render(camera)
    ee = gripper_pose()
    Image.fromarray(rgb).save(root / "rgb.png")
    Image.fromarray(np.full((H, W), 500, np.uint16)).save(root / "depth16.png")
    np.save(root / "depth.npy", depth.astype(np.float32))
    (root / "text.txt").write_text("not an image\n")
    (root / "empty.png").write_bytes(b"")
    (root / "folder").mkdir()
    (root / "binary.bin").write_bytes(bytes(range(256)) * 4)
    # depth variants
    np.save(root / "depth_big_endian.npy", depth.astype(">f4"))
    (root / "depth_text.npy").write_text("1.0 2.0\n3.0 4.0\n")
    (root / "depth_empty.npy").write_bytes(b"")
    np.save(root / "depth_objects.npy", np.array([{"a": 1}, None], dtype=object), allow_pickle=True)
    (root / "depth_pickle.npy").write_bytes(pickle.dumps([[1.0, 2.0], [3.0, 4.0]]))
    np.save(root / "depth_bool.npy", np.ones((H, W), bool))
    np.save(root / "depth_3d.npy", np.ones((H, W, 3), np.float32))
    (root / "depth.txt").write_text("1.0\n")
    (root / "depth_text.png").write_text("1.0\n")
    # camera variants
    good_camera = {"K": camera.K.tolist(), "width": W, "height": H, "cam_from_world": camera.cam_from_world.tolist()}
    _write_json(root / "camera.json", good_camera)
    broken_cameras = {
        "ragged_K": {"K": [[20.0, 0.0, 19.5], [0.0, 20.0], [0.0, 0.0, 1.0]]},
        "K_strings": {"K": [["20", "0", "19.5"], ["0", "20", "14.5"], ["0", "0", "1"]]},
        "width_abc": {"width": "abc"},
        "width_null": {"width": None},
        "width_fraction": {"width": 40.5},
        "height_zero": {"height": 0},
        "height_true": {"height": True},
        "pose_3x4": {"cam_from_world": camera.cam_from_world[:3].tolist()},
        "pose_null": {"cam_from_world": None},
    }
    for name, change in broken_cameras.items():
        _write_json(root / f"camera_{name}.json", {**good_camera, **change})
    pose6 = {"K": camera.K.tolist(), "width": W, "height": H, "pose6": [0.0, 0.0, 1.0, 180.0, 0.0, 0.0]}
    _write_json(root / "camera_degrees_string.json", {**pose6, "degrees": "false"})
    _write_json(root / "camera_axes_number.json", {**pose6, "euler_axes": 3})
    _write_json(root / "camera_list.json", [good_camera])
    _write_json(root / "camera_typo.json", {**good_camera, "heigth": H})
    _write_json(root / "camera_axes_without_pose6.json", {**good_camera, "euler_axes": "ZYX"})
    (root / "camera_invalid.json").write_text('{"K": [[1, 0, 0]')
    # end-effector variants
    good_ee = {"position": ee.position.tolist(), "quat": ee.quat.tolist(), "quat_order": "xyzw", "is_open": True}
    _write_json(root / "ee.json", good_ee)
    broken_ees = {
        "is_open_string": {"is_open": "false"},
        "is_open_number": {"is_open": 0},
        "is_open_null": {"is_open": None},
        "position_string": {"position": "0.5 0.0 0.3"},
        "position_short": {"position": [0.5, 0.0]},
        "quat_ragged": {"quat": [[0.0, 1.0], [0.0]]},
        "quat_order_number": {"quat_order": 1},
        "width_string": {"gripper_width_m": "0.08"},
    }
    for name, change in broken_ees.items():
        _write_json(root / f"ee_{name}.json", {**good_ee, **change})
    euler = {"position": ee.position.tolist(), "euler": [180.0, 0.0, 0.0], "is_open": True}
    _write_json(root / "ee_degrees_string.json", {**euler, "degrees": "false"})
    _write_json(root / "ee_list.json", [good_ee])
    _write_json(root / "ee_typo.json", {**good_ee, "quat_ordr": "wxyz"})
    _write_json(root / "ee_matrix_and_position.json", {"matrix": ee.world_from_ee.tolist(), "position": [0, 0, 0],
                                                        "is_open": True})  # fmt: skip
    _write_json(root / "ee_no_quat_order.json", {key: value for key, value in good_ee.items() if key != "quat_order"})
    # calibration (check-calibration) and its variants
    cell = {"cameras": {"front": {"intrinsics": {"K": camera.K.tolist(), "width": W, "height": H},
                                  "world_from_cam": camera.world_from_cam.tolist()}}}  # fmt: skip
    _write_json(root / "cell.json", cell)
    _write_json(root / "cell_list.json", [cell])
    (root / "cell_invalid.json").write_text("{")
    ragged = {"cameras": {"front": {**cell["cameras"]["front"], "intrinsics": {"K": [[1, 0], [0, 1, 0]], "width": W,
                                                                                 "height": H}}}}  # fmt: skip
    _write_json(root / "cell_ragged.json", ragged)
    front = cell["cameras"]["front"]
    _write_json(root / "cell_width_abc.json", {"cameras": {"front": {**front, "intrinsics": {
        "fx": 20.0, "fy": 20.0, "cx": 19.5, "cy": 14.5, "width": "abc", "height": H}}}})  # fmt: skip
    _write_json(root / "cell_fx_string.json", {"cameras": {"front": {**front, "intrinsics": {
        "fx": "20", "fy": 20.0, "cx": 19.5, "cy": 14.5, "width": W, "height": H}}}})  # fmt: skip
    euler_pose = {"xyz": [0.0, 0.0, 1.0], "euler": [180.0, 0.0, 0.0], "degrees": "false"}
    _write_json(root / "cell_degrees_string.json",
                {"cameras": {"front": {"intrinsics": front["intrinsics"], "world_from_cam": euler_pose}}})  # fmt: skip
    _write_json(root / "cell_typo.json", {"cameras": {"front": {**front, "intrinsics": {**front["intrinsics"],
                                                                                         "hieght": H}}}})  # fmt: skip
    _write_json(
        root / "cell_camera_typo.json", {"cameras": {"front": {**front, "world_from_camera": np.eye(4).tolist()}}}
    )
    _write_json(root / "cell_top_typo.json", {**cell, "world_from_bsae": np.eye(4).tolist()})
    quat_pose = {"xyz": [0.0, 0.0, 1.0], "quat": [1.0, 0.0, 0.0, 0.0], "quat_oder": "wxyz"}
    _write_json(root / "cell_pose_typo.json",
                {"cameras": {"front": {"intrinsics": front["intrinsics"], "world_from_cam": quat_pose}}})  # fmt: skip
    (root / "pose.txt").write_text(" ".join(f"{x:.12f}" for x in ee.world_from_ee.reshape(-1)))
    # datasets (inspect, augment, regenerate)
    n = 3
    writer = Hdf5Writer(root / "demo.hdf5", data_attrs={"env_args": {"env_kwargs": {"control_freq": 20}}})
    columns = {
        "actions": np.zeros((n, 7)),
        "obs/agentview_image": np.zeros((n, H, W, 3), np.uint8),
        "obs/agentview_depth": np.ones((n, H, W), np.float32),
        "obs/agentview_K": np.broadcast_to(fixed_camera(W, H).K, (n, 3, 3)).copy(),
        "obs/agentview_cam_from_world": np.broadcast_to(np.eye(4), (n, 4, 4)).copy(),
        "obs/robot0_eef_pos": np.zeros((n, 3)),
        "obs/robot0_eef_quat": np.tile([0.0, 0.0, 0.0, 1.0], (n, 1)),
        "obs/robot0_gripper_qpos": np.zeros((n, 2)),
    }
    writer.write_episode(Episode(0, columns))
    writer.finalize({})
    spec = regenerated_spec(RegenerateConfig(("agentview",), W, H))  # the layout of an `aimbot regenerate` output
    (root / "spec.toml").write_text(spec)
    (root / "spec_mismatch.toml").write_text(spec.replace("obs/agentview_depth", "obs/agentview_dpth"))
    (root / "spec_invalid.toml").write_text("[cameras.agentview\n")
    for name, typo in {"kindd": ('kind = "fixed"', 'kindd = "wrist"'),
                       "rotation": ("rotation_convention =", "rotation_conventoin ="),
                       "gripperr": ("[gripper]", "[gripperr]")}.items():  # fmt: skip
        assert typo[0] in spec
        (root / f"spec_typo_{name}.toml").write_text(spec.replace(*typo))
    from_cell = spec.replace('K = "obs/agentview_K"', 'K = "file:cell_invalid.json#cameras.front.intrinsics"')
    assert from_cell != spec
    (root / "spec_calibration_invalid.toml").write_text(from_cell)
    (root / "spec_calibration_camera.toml").write_text(from_cell.replace("cell_invalid.json#cameras.front",
                                                                         "cell.json#cameras.frnt"))  # fmt: skip
    no_order = "\n".join(line for line in spec.splitlines() if not line.startswith("rotation_convention"))
    (root / "spec_no_rotation_convention.toml").write_text(no_order)
    (root / "text.hdf5").write_text("not HDF5\n")
    for name, info in (("info_list", "[1, 2]"), ("info_no_features", "{}"), ("info_invalid", "{")):
        (root / name / "meta").mkdir(parents=True)
        (root / name / "meta" / "info.json").write_text(info)
    (root / "info_binary" / "meta").mkdir(parents=True)
    (root / "info_binary" / "meta" / "info.json").write_bytes(b"\xff\xfe\x00binary")
    (root / "no_meta").mkdir()
    return root


def render(**changes: str) -> list[str]:
    """``aimbot render`` on the good inputs, with ``changes`` (flag without dashes -> file) applied."""
    files = {"rgb": "rgb.png", "depth": "depth.npy", "camera": "camera.json", "ee": "ee.json", "out": "new/out.png"}
    files.update(changes)
    return ["render", *(item for flag, name in files.items() for item in (f"--{flag.replace('_', '-')}", name))]


def check_calibration(
    image: str = "rgb.png", calibration: str = "cell.json", out: str = "new/overlay.png"
) -> list[str]:
    """``aimbot check-calibration`` on the good inputs (the pose comes from pose.txt at run time)."""
    return ["check-calibration", image, "--calibration", calibration, "--camera", "front", "--ee-frame", "world",
            "--ee-pose", "@pose", "--out", out]  # fmt: skip


def inspect_with_spec(spec: str) -> list[str]:
    """``aimbot inspect`` of the good HDF5 file with ``--spec spec``."""
    return ["inspect", "demo.hdf5", "--spec", spec]


def regenerate(source: str = "demo.hdf5", destination: str = "new/regen.hdf5", *extra: str) -> list[str]:
    return ["regenerate", source, destination, "--cameras", "agentview", "--quiet", *extra]


# (scenario id, command line relative to the inputs folder, text the error line must contain)
SCENARIOS: list[tuple[str, list[str], str]] = [
    # render: --rgb
    ("rgb-is-npy", render(rgb="depth.npy"), "rgb: "),
    ("rgb-is-text", render(rgb="text.txt"), "is not a readable image"),
    ("rgb-is-empty", render(rgb="empty.png"), "is empty"),
    ("rgb-is-directory", render(rgb="folder"), "is a directory"),
    ("rgb-missing", render(rgb="missing.png"), "does not exist"),
    ("rgb-is-16-bit", render(rgb="depth16.png"), "16-bit or float"),
    # render: --camera
    ("camera-K-ragged", render(camera="camera_ragged_K.json"), '"K" is ragged'),
    ("camera-K-strings", render(camera="camera_K_strings.json"), '"K" is [["20"'),
    ("camera-width-abc", render(camera="camera_width_abc.json"), '"width" is "abc" (a string)'),
    ("camera-width-null", render(camera="camera_width_null.json"), '"width" is null'),
    ("camera-width-fraction", render(camera="camera_width_fraction.json"), '"width" is 40.5'),
    ("camera-height-zero", render(camera="camera_height_zero.json"), '"height" is 0'),
    ("camera-height-boolean", render(camera="camera_height_true.json"), '"height" is true (a boolean)'),
    ("camera-pose-3x4", render(camera="camera_pose_3x4.json"), "expected (4, 4)"),
    ("camera-pose-null", render(camera="camera_pose_null.json"), '"cam_from_world" is null'),
    ("camera-degrees-string", render(camera="camera_degrees_string.json"), '"degrees" is "false" (a string)'),
    ("camera-axes-number", render(camera="camera_axes_number.json"), '"euler_axes" is 3'),
    ("camera-is-png", render(camera="rgb.png"), "is not a text file"),
    ("camera-is-directory", render(camera="folder"), "is a directory"),
    ("camera-holds-list", render(camera="camera_list.json"), "holds an array, not an object"),
    ("camera-invalid-json", render(camera="camera_invalid.json"), "is not valid JSON"),
    ("camera-empty", render(camera="empty.png"), "is empty"),
    ("camera-key-typo", render(camera="camera_typo.json"), "camera_typo.json: heigth: unknown key; did you mea"),
    ("camera-axes-without-pose6", render(camera="camera_axes_without_pose6.json"), "euler_axes: unknown key"),
    # render: --ee
    ("ee-is-open-string", render(ee="ee_is_open_string.json"), '"is_open" is "false" (a string)'),
    ("ee-is-open-number", render(ee="ee_is_open_number.json"), '"is_open" is 0 (a number)'),
    ("ee-is-open-null", render(ee="ee_is_open_null.json"), '"is_open" is null'),
    ("ee-position-string", render(ee="ee_position_string.json"), '"position" is "0.5 0.0 0.3" (a string)'),
    ("ee-position-short", render(ee="ee_position_short.json"), "expected (3,)"),
    ("ee-quat-ragged", render(ee="ee_quat_ragged.json"), '"quat" is ragged'),
    ("ee-quat-order-number", render(ee="ee_quat_order_number.json"), '"quat_order" is 1'),
    ("ee-width-string", render(ee="ee_width_string.json"), '"gripper_width_m" is "0.08"'),
    ("ee-degrees-string", render(ee="ee_degrees_string.json"), '"degrees" is "false" (a string)'),
    ("ee-holds-list", render(ee="ee_list.json"), "holds an array"),
    ("ee-key-typo", render(ee="ee_typo.json"), "ee_typo.json: quat_ordr: unknown key; did you mean 'quat_order'?"),
    ("ee-matrix-and-position", render(ee="ee_matrix_and_position.json"), "position: unknown key"),
    ("ee-no-quat-order", render(ee="ee_no_quat_order.json"), "ee_no_quat_order.json: quat_order: is missing"),
    ("ee-is-binary", render(ee="binary.bin"), "is not a text file"),
    # render: --depth
    ("depth-text-npy", render(depth="depth_text.npy"), "no .npy header"),
    ("depth-empty-npy", render(depth="depth_empty.npy"), "is empty"),
    ("depth-object-array", render(depth="depth_objects.npy"), "pickled Python objects"),
    ("depth-raw-pickle", render(depth="depth_pickle.npy"), "no .npy header"),
    ("depth-bool", render(depth="depth_bool.npy"), "holds a bool array"),
    ("depth-3d", render(depth="depth_3d.npy"), "holds an array of shape (30, 40, 3)"),
    ("depth-unknown-extension", render(depth="depth.txt"), "has the extension '.txt'"),
    ("depth-directory", render(depth="folder"), "is a directory"),
    ("depth-png-is-text", render(depth="depth_text.png"), "is not a readable PNG"),
    ("depth-16-bit-needs-scale", render(depth="depth16.png"), "depth_scale: is needed"),
    # render: --out (nothing may be created, not even the folder "new")
    ("out-unknown-extension", render(out="new/out.xyz"), "has the extension '.xyz'"),
    ("out-no-extension", render(out="new/out"), "has the extension '(none)'"),
    ("out-directory-named-png", render(out="dir.png"), "is a directory"),
    ("out-under-a-file", render(out="rgb.png/out.png"), "which is a file"),
    ("out-name-too-long", render(out=f"new/{LONG}.png"), "bytes long"),
    ("out-folder-name-too-long", render(out=f"new/{LONG}/out.png"), "bytes long"),
    ("bad-input-creates-no-folder", render(ee="ee_is_open_string.json", out="deep/new/out.png"), '"is_open"'),
    ("style-unknown", render() + ["--style", "neon"], "style: is 'neon'"),
    # inspect
    ("inspect-info-json-list", ["inspect", "info_list"], "holds an array, not an object"),
    ("inspect-info-json-binary", ["inspect", "info_binary"], "is not a text file"),
    ("inspect-info-json-invalid", ["inspect", "info_invalid"], "is not valid JSON"),
    ("inspect-info-json-no-features", ["inspect", "info_no_features"], 'no "features" object'),
    ("inspect-directory-without-meta", ["inspect", "no_meta"], "without meta/info.json"),
    ("inspect-missing", ["inspect", "missing.hdf5"], "no such file or directory"),
    ("inspect-text-hdf5", ["inspect", "text.hdf5"], "is not an HDF5 file"),
    ("inspect-unknown-file-type", ["inspect", "text.txt"], "unknown dataset file type"),
    ("inspect-spec-binary", inspect_with_spec("rgb.png"), "is not a text file"),
    ("inspect-spec-directory", inspect_with_spec("folder"), "is a directory"),
    ("inspect-spec-missing", inspect_with_spec("missing.toml"), "does not exist"),
    ("inspect-spec-invalid", inspect_with_spec("spec_invalid.toml"), "is not valid TOML"),
    ("inspect-spec-mismatch", inspect_with_spec("spec_mismatch.toml"), "key 'obs/agentview_dpth'"),
    (
        "inspect-spec-kind-typo",
        inspect_with_spec("spec_typo_kindd.toml"),
        "spec_typo_kindd.toml: cameras.agentview.kindd: unknown key; did you mean 'kind'?",
    ),
    (
        "inspect-spec-rotation-typo",
        inspect_with_spec("spec_typo_rotation.toml"),
        "spec_typo_rotation.toml: end_effector.rotation_conventoin: unknown key; did you mean 'rotation_convention'?",
    ),
    (
        "inspect-spec-table-typo",
        inspect_with_spec("spec_typo_gripperr.toml"),
        "spec_typo_gripperr.toml: gripperr: unknown table; did you mean 'gripper'?",
    ),
    (
        "inspect-spec-no-rotation-convention",
        inspect_with_spec("spec_no_rotation_convention.toml"),
        "end_effector.rotation_convention is missing",
    ),
    (
        "inspect-spec-calibration-invalid-json",
        inspect_with_spec("spec_calibration_invalid.toml"),
        "spec_calibration_invalid.toml: cameras.agentview.K: cell_invalid.json is not valid JSON",
    ),
    (
        "inspect-spec-calibration-camera-typo",
        inspect_with_spec("spec_calibration_camera.toml"),
        "cameras.agentview.K: cell.json cameras.frnt: unknown key; did you mean 'front'?",
    ),
    (
        "augment-spec-kind-typo",
        ["augment", "demo.hdf5", "new/out", "--spec", "spec_typo_kindd.toml", "--quiet"],
        "cameras.agentview.kindd: unknown key",
    ),
    # check-calibration
    ("calibration-image-text", check_calibration(image="text.txt"), "image: "),
    ("calibration-image-directory", check_calibration(image="folder"), "is a directory"),
    ("calibration-image-empty", check_calibration(image="empty.png"), "is empty"),
    ("calibration-image-npy", check_calibration(image="depth.npy"), "is not a readable image"),
    ("calibration-file-binary", check_calibration(calibration="rgb.png"), "is not a text file"),
    ("calibration-file-directory", check_calibration(calibration="folder"), "is a directory"),
    ("calibration-file-missing", check_calibration(calibration="missing.json"), "does not exist"),
    ("calibration-file-list", check_calibration(calibration="cell_list.json"), 'has no "cameras"'),
    ("calibration-file-invalid", check_calibration(calibration="cell_invalid.json"), "is not valid JSON"),
    ("calibration-K-ragged", check_calibration(calibration="cell_ragged.json"), "intrinsics"),
    ("calibration-width-abc", check_calibration(calibration="cell_width_abc.json"), '"width" is "abc" (a string)'),
    ("calibration-fx-string", check_calibration(calibration="cell_fx_string.json"), '"fx" is "20" (a string)'),
    ("calibration-degrees-string", check_calibration(calibration="cell_degrees_string.json"), '"degrees" is "false"'),
    (
        "calibration-quaternion-without-order",
        "check-calibration rgb.png --calibration cell.json --camera front --ee-frame world "
        "--ee-pose 0 0 0.5 1 0 0 0 --out new/overlay.png".split(),
        "--quat-order: is missing for a 7-number --ee-pose",
    ),
    (
        "calibration-intrinsics-typo",
        check_calibration(calibration="cell_typo.json"),
        "cell_typo.json: cameras.front.intrinsics.hieght: unknown key; did you mean 'height'?",
    ),
    (
        "calibration-camera-typo",
        check_calibration(calibration="cell_camera_typo.json"),
        "cell_camera_typo.json: cameras.front.world_from_camera: unknown key; did you mean 'world_from_cam'?",
    ),
    (
        "calibration-top-typo",
        check_calibration(calibration="cell_top_typo.json"),
        "cell_top_typo.json: world_from_bsae: unknown key; did you mean 'world_from_base'?",
    ),
    (
        "calibration-pose-typo",
        check_calibration(calibration="cell_pose_typo.json"),
        "cameras.front.world_from_cam.quat_oder: unknown key; did you mean 'quat_order'?",
    ),
    ("calibration-out-extension", check_calibration(out="new/overlay.jpeg2"), "has the extension"),
    ("calibration-out-directory", check_calibration(out="dir.png"), "is a directory"),
    ("calibration-out-under-file", check_calibration(out="rgb.png/overlay.png"), "which is a file"),
    ("calibration-out-too-long", check_calibration(out=f"new/{LONG}.png"), "bytes long"),
    # regenerate
    ("regenerate-size-odd", regenerate("demo.hdf5", "new/regen.hdf5", "--size", "63"), "size: is 63x63"),
    ("regenerate-size-odd-height", regenerate("demo.hdf5", "new/regen.hdf5", "--size", "64x63"), "e.g. 64x64"),
    ("regenerate-size-zero", regenerate("demo.hdf5", "new/regen.hdf5", "--size", "0"), "'0' is not an image size"),
    ("regenerate-size-text", regenerate("demo.hdf5", "new/regen.hdf5", "--size", "big"), "'big' is not an image size"),
    ("regenerate-no-cameras", regenerate("demo.hdf5", "new/regen.hdf5", "--cameras", ","), "cameras: is empty"),
    ("regenerate-source-missing", regenerate(source="missing.hdf5"), "source: "),
    ("regenerate-source-directory", regenerate(source="folder"), "is a directory"),
    ("regenerate-source-empty", regenerate(source="empty.png"), "is empty"),
    ("regenerate-source-text", regenerate(source="text.hdf5"), "is not an HDF5 file"),
    ("regenerate-destination-extension", regenerate(destination="new/regen.xyz"), "has no .hdf5 suffix"),
    ("regenerate-destination-is-directory", regenerate(destination="dir.hdf5"), "is a directory"),
    ("regenerate-destination-under-file", regenerate(destination="rgb.png/regen.hdf5"), "which is a file"),
    ("regenerate-destination-too-long", regenerate(destination=f"new/{'y' * 250}.hdf5"), "bytes long"),
    # augment (its file arguments)
    ("augment-spec-binary", ["augment", "demo.hdf5", "new/out", "--spec", "rgb.png", "--quiet"], "is not a text file"),
    ("augment-spec-directory", ["augment", "demo.hdf5", "new/out", "--spec", "folder", "--quiet"], "is a directory"),
    ("augment-source-text", ["augment", "text.txt", "new/out", "--spec", "spec.toml", "--quiet"], "unknown dataset"),
    (
        "augment-spec-mismatch",
        ["augment", "demo.hdf5", "new/out", "--spec", "spec_mismatch.toml", "--quiet"],
        "does not fit the dataset (cameras.agentview.depth: key 'obs/agentview_dpth' not found",
    ),  # fmt: skip
    ("augment-source-not-hdf5", ["augment", "text.hdf5", "new/out", "--spec", "spec.toml"], "is not an HDF5 file"),
    # view
    ("view-missing", ["view", "missing.hdf5"], "dataset: missing.hdf5: no such file or directory"),
    ("view-source-text", ["view", "text.hdf5"], "is not an HDF5 file"),
    ("view-episode-missing", ["view", "demo.hdf5", "--spec", "spec.toml", "--episode", "5"], "--episode: 5 is not an"),
    ("view-out-extension", ["view", "demo.hdf5", "--out", "new/episode.png"], "--out: new/episode.png has the ext"),
    ("view-style-unknown", ["view", "demo.hdf5", "--style", "nope"], "--style: is 'nope': it names 'nope'"),
    ("view-spec-mismatch", ["view", "demo.hdf5", "--spec", "spec_mismatch.toml"], "key 'obs/agentview_dpth'"),
]


def compile_notices() -> tuple[str, str]:
    """The one line a command prints before compiling the kernels, or before drawing while they compile in the
    background (a cold cache); not an error line."""
    from aimbot.kernels import BACKGROUND_NOTICE, COMPILE_NOTICE, COMPILE_SECONDS

    return COMPILE_NOTICE.format(seconds=COMPILE_SECONDS), BACKGROUND_NOTICE.format(seconds=COMPILE_SECONDS)


def snapshot(root: Path) -> dict[str, tuple[int, int]]:
    """Every path under ``root`` with its size and modification time (folders included)."""
    return {str(p.relative_to(root)): (p.lstat().st_size, p.lstat().st_mtime_ns) for p in root.rglob("*")}


def run_in(root: Path, argv: list[str], monkeypatch: pytest.MonkeyPatch) -> int:
    """``aimbot ARGV`` in-process from ``root`` (an uncaught exception fails the test: it would be a
    traceback); argparse's own usage errors come back as their exit code."""
    pose = (root / "pose.txt").read_text().split()
    argv = [item for arg in argv for item in (pose if arg == "@pose" else [arg])]
    monkeypatch.chdir(root)
    try:
        return main(argv)
    except SystemExit as exit_:
        return int(exit_.code or 0)


@pytest.fixture(scope="module")
def directories(inputs: Path) -> Path:
    """Folders whose names look like output files (``dir.png``, ``dir.hdf5``)."""
    (inputs / "dir.png").mkdir(exist_ok=True)
    (inputs / "dir.hdf5").mkdir(exist_ok=True)
    return inputs


@pytest.mark.parametrize(("argv", "expected"), [s[1:] for s in SCENARIOS], ids=[s[0] for s in SCENARIOS])
def test_error_keeps_the_promise(directories: Path, argv: list[str], expected: str, monkeypatch, capsys) -> None:
    root = directories
    before = snapshot(root)
    code = run_in(root, argv, monkeypatch)
    captured = capsys.readouterr()
    lines = [line for line in captured.err.strip().splitlines() if line not in compile_notices()]
    assert code == 2, captured.err
    assert "Traceback" not in captured.err + captured.out
    assert len(lines) == 1, captured.err
    match = PROMISE.match(lines[0])
    assert match is not None, lines[0]
    assert match["command"] == argv[0]
    assert expected in lines[0]
    assert snapshot(root) == before, "the command wrote or left something behind"


def test_the_scenarios_cover_every_class() -> None:
    """At least the 54 scenarios of the acceptance run, and a distinct id each."""
    ids = [s[0] for s in SCENARIOS]
    assert len(ids) >= 54 and len(set(ids)) == len(ids)


def test_inspect_still_prints_the_report_on_a_mismatch(directories: Path, monkeypatch, capsys) -> None:
    assert run_in(directories, inspect_with_spec("spec_mismatch.toml"), monkeypatch) == 2
    captured = capsys.readouterr()
    assert "obs/agentview_image" in captured.out and "1 problem(s)" in captured.out
    assert "cameras.agentview.depth: key 'obs/agentview_dpth' not found" in captured.out


def test_big_endian_depth_renders_like_native(directories: Path, monkeypatch, capsys) -> None:
    root = directories
    assert run_in(root, render(out="native/out.png"), monkeypatch) == 0, capsys.readouterr().err
    assert run_in(root, render(depth="depth_big_endian.npy", out="swapped/out.png"), monkeypatch) == 0
    native = np.asarray(Image.open(root / "native/out.png"))
    assert not np.array_equal(native, np.asarray(Image.open(root / "rgb.png")))  # the cue is drawn
    np.testing.assert_array_equal(np.asarray(Image.open(root / "swapped/out.png")), native)
    assert sorted(p.name for p in (root / "native").iterdir()) == ["out.png"]  # no temporary file left


def test_check_calibration_warns_when_the_ee_is_off_image(directories: Path, monkeypatch, capsys) -> None:
    root = directories
    argv = check_calibration(out="overlays/on.png")
    assert run_in(root, argv, monkeypatch) == 0
    assert "warning" not in capsys.readouterr().err
    pose = np.array((root / "pose.txt").read_text().split(), float).reshape(4, 4)
    pose[:3, 3] += fixed_camera(W, H).world_from_cam[:3, 0]  # 1 m to the camera's right: off the 40x30 image
    off = [f"{x:.12f}" for x in pose.reshape(-1)]
    argv = [*argv[: argv.index("@pose")], *off, *argv[argv.index("@pose") + 1 :]]
    assert run_in(root, [a if a != "overlays/on.png" else "overlays/off.png" for a in argv], monkeypatch) == 0
    err = capsys.readouterr().err
    assert "aimbot check-calibration: warning: the end-effector is at pixel" in err and "outside the 40x30" in err


def test_the_entry_point_prints_one_line_and_exits_2(directories: Path) -> None:
    """Through ``python -m aimbot.cli`` itself: the exit code and stderr a shell sees."""
    done = subprocess.run([sys.executable, "-m", "aimbot.cli", *render(rgb="depth.npy")], cwd=directories,
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert done.returncode == 2
    assert PROMISE.match(done.stderr.strip()) and "Traceback" not in done.stderr
    assert not (directories / "new").exists()


def test_the_documented_check_calibration_example_sees_the_gripper(tmp_path: Path, monkeypatch, capsys) -> None:
    """docs/robot.md's calibration file and command: the end-effector lands inside the 640x480 image."""
    text = (Path(__file__).resolve().parents[1] / "docs" / "robot.md").read_text()
    (tmp_path / "cell.json").write_text(text.split("```json\n", 1)[1].split("```", 1)[0])
    command = text.split("aimbot check-calibration frame_left.png", 1)[1].split("```", 1)[0]
    argv = ["check-calibration", "frame_left.png", *command.replace("\\\n", " ").split()]
    Image.fromarray(np.zeros((480, 640, 3), np.uint8)).save(tmp_path / "frame_left.png")
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 0
    captured = capsys.readouterr()
    assert "end-effector at pixel" in captured.out and "warning" not in captured.err


def test_a_failed_write_leaves_nothing_behind(tmp_path: Path) -> None:
    """write_output removes its temporary file and the folders it made when the write fails midway."""
    from aimbot.io import output_file, write_output

    target = output_file(tmp_path / "a" / "b" / "out.png")
    assert not (tmp_path / "a").exists()  # checking creates nothing

    def half_write(temporary: Path) -> None:
        temporary.write_bytes(b"\x89PNG half")
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        write_output(target, half_write)
    assert list(tmp_path.iterdir()) == []
    (tmp_path / "a").mkdir()  # a folder that was there before stays
    with pytest.raises(KeyboardInterrupt):
        write_output(target, half_write)
    assert [p.name for p in tmp_path.rglob("*")] == ["a"]
    write_output(target, lambda temporary: temporary.write_bytes(b"done"))
    assert [p.name for p in (tmp_path / "a" / "b").iterdir()] == ["out.png"] and target.read_bytes() == b"done"
