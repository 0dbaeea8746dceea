"""Image layouts of datasets: recorded in every sink's output and self-checked by ``aimbot inspect``.

Uses the regenerated robosuite Lift recording (tests/datasets/conftest.py): real depth, cameras and
end-effector poses, images bottom-up as MuJoCo renders them (layout ``"opengl"``).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

h5py = pytest.importorskip("h5py", reason="h5py is needed for HDF5 datasets (pip install aimbot[datasets])")
pytest.importorskip("pyarrow", reason="pyarrow is needed for LeRobot datasets (pip install aimbot[datasets])")

from aimbot.cli import main  # noqa: E402
from aimbot.datasets.hdf5 import Hdf5Reader  # noqa: E402
from aimbot.datasets.job import augment_dataset, open_sink  # noqa: E402
from aimbot.datasets.lerobot import with_feature_metadata  # noqa: E402
from aimbot.datasets.spec import layout_orientation, orientation_layout  # noqa: E402
from aimbot.sim.orientation import IMAGE_LAYOUTS, rotated_180  # noqa: E402

CAMERAS = ("agentview", "robot0_eye_in_hand")


def test_orientation_names_map_to_layouts() -> None:
    assert [orientation_layout(o) for o in ("none", "flip_vertical", "flip_horizontal", "rotate_180")] == [
        "flipud", "opengl", "rot180", "flipud_rot180"]  # fmt: skip
    for name in IMAGE_LAYOUTS:
        assert orientation_layout(layout_orientation(name)) == name
        assert rotated_180(rotated_180(name)) == name
    assert rotated_180("opengl") == "rot180" and rotated_180("flipud") == "flipud_rot180"


def rewrite_images(path: Path, transform, *, drop_record: bool = False) -> None:
    """Apply ``transform`` ``(T, H, W, ...) -> same`` to every camera's RGB and depth of every demo."""
    with h5py.File(path, "r+") as f:
        for demo in f["data"].values():
            for camera in CAMERAS:
                for key in (f"obs/{camera}_image", f"obs/{camera}_depth"):
                    demo[key][...] = transform(demo[key][...])
        if drop_record:
            record = json.loads(f["data"].attrs["aimbot_regenerate"])
            del record["image_layout"]
            f["data"].attrs["aimbot_regenerate"] = json.dumps(record)


def test_inspect_finds_the_layout_of_a_real_recording(regenerated, capsys) -> None:
    source, spec = regenerated
    assert main(["inspect", str(source), "--spec", str(spec)]) == 0
    out = capsys.readouterr().out
    assert "agentview: declared 'opengl' (flip_vertical), gripper lands in 'opengl'" in out
    assert "robot0_eye_in_hand: declared 'opengl'" in out and "DISAGREES" not in out


def test_inspect_catches_images_written_in_another_layout(regenerated_copy, capsys) -> None:
    source, spec = regenerated_copy
    # written top-down (np.flipud of the render, the official AimBot LIBERO layout), declared "opengl"
    rewrite_images(source, lambda a: a[:, ::-1])
    assert main(["inspect", str(source), "--spec", str(spec)]) == 2
    out, err = capsys.readouterr()
    assert err.startswith("aimbot inspect: error: --spec: ") and len(err.splitlines()) == 1
    assert "cameras.agentview.orientation: declared image layout 'opengl'" in err
    assert "lands on the gripper only in layout 'flipud'" in err and 'set orientation = "none"' in err
    assert "agentview: declared 'opengl' (flip_vertical), DISAGREES" in out


def test_inspect_catches_a_spec_that_disagrees_with_the_recorded_layout(regenerated_copy, tmp_path, capsys) -> None:
    source, spec = regenerated_copy
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(spec.read_text().replace('orientation = "flip_vertical"', 'orientation = "flip_horizontal"'))
    assert main(["inspect", str(source), "--spec", str(wrong)]) == 2
    err = capsys.readouterr().err
    assert "cameras.agentview.orientation: is 'flip_horizontal' (layout 'rot180')" in err
    assert "aimbot_regenerate[\"image_layout\"] says its images are 'opengl'" in err
    # without the record, the self-check on depth catches it and names the layout found
    rewrite_images(source, lambda a: a, drop_record=True)
    assert main(["inspect", str(source), "--spec", str(wrong)]) == 2
    err = capsys.readouterr().err
    assert "declared image layout 'rot180'" in err and "only in layout 'opengl'" in err
    assert 'set orientation = "flip_vertical"' in err


def test_augment_refuses_a_spec_that_disagrees_with_the_recorded_layout(regenerated, tmp_path) -> None:
    from aimbot.datasets.spec import SpecError

    source, spec = regenerated
    wrong = tmp_path / "wrong.toml"
    wrong.write_text(spec.read_text().replace('orientation = "flip_vertical"', 'orientation = "none"'))
    reader = Hdf5Reader(source)
    writer, layout = open_sink(tmp_path / "out.hdf5", "hdf5", reader.metadata)
    with pytest.raises(SpecError, match="says its images are 'opengl'"):
        augment_dataset(reader, writer, wrong, "default", layout=layout, progress=False, limit=1)
    assert not (tmp_path / "out.hdf5").exists()


def _augment(source: Path, spec: Path, out: Path, fmt: str, layout_name: str = "same", keep_raw: bool = False):
    reader = Hdf5Reader(source)
    writer, layout = open_sink(out, fmt, reader.metadata, layout=layout_name, libero_image_size=None)
    augment_dataset(reader, writer, spec, "default", layout=layout, progress=False, limit=1, keep_raw=keep_raw,
                    task="lift the cube")  # fmt: skip


@pytest.mark.parametrize("version", ["lerobot-v21", "lerobot-v30"])
def test_lerobot_outputs_record_the_layout(regenerated, tmp_path, version) -> None:
    source, spec = regenerated
    _augment(source, spec, tmp_path / "same", version, keep_raw=True)
    info = with_feature_metadata(json.loads((tmp_path / "same" / "meta" / "info.json").read_text()))
    assert info["aimbot"]["image_layout"] == {
        "obs/agentview_image": "opengl", "obs/robot0_eye_in_hand_image": "opengl",
        "obs/agentview_image_raw": "opengl", "obs/robot0_eye_in_hand_image_raw": "opengl",
    }  # fmt: skip
    _augment(source, spec, tmp_path / "openpi", version, "openpi-libero")
    info = with_feature_metadata(json.loads((tmp_path / "openpi" / "meta" / "info.json").read_text()))
    # openpi's LIBERO conversion turns the bottom-up render by 180 degrees: "rot180"
    assert info["aimbot"]["image_layout"] == {"image": "rot180", "wrist_image": "rot180"}


def test_openpi_layout_of_a_top_down_source_is_recorded_as_turned(regenerated_copy, tmp_path) -> None:
    source, spec = regenerated_copy
    rewrite_images(source, lambda a: a[:, ::-1], drop_record=True)  # top-down source ("flipud")
    spec.write_text(spec.read_text().replace('orientation = "flip_vertical"', 'orientation = "none"'))
    _augment(source, spec, tmp_path / "openpi", "lerobot-v30", "openpi-libero")
    info = with_feature_metadata(json.loads((tmp_path / "openpi" / "meta" / "info.json").read_text()))
    assert info["aimbot"]["image_layout"] == {"image": "flipud_rot180", "wrist_image": "flipud_rot180"}


def test_hdf5_outputs_record_the_layout(regenerated, tmp_path) -> None:
    source, spec = regenerated
    _augment(source, spec, tmp_path / "out.hdf5", "hdf5")
    with h5py.File(tmp_path / "out.hdf5") as f:
        record = json.loads(f["data"].attrs["aimbot"])
    assert record["image_layout"] == {"obs/agentview_image": "opengl", "obs/robot0_eye_in_hand_image": "opengl"}
    _augment(source, spec, tmp_path / "libero", "libero-hdf5")
    (task_file,) = sorted((tmp_path / "libero").glob("*_demo.hdf5"))
    assert task_file.name == "lift_the_cube_demo.hdf5"
    with h5py.File(task_file) as f:
        record = json.loads(f["data"].attrs["aimbot"])
        (demo,) = f["data"].values()
        assert demo["obs/agentview_rgb"].shape[1:] == (80, 64, 3)
    assert record["image_layout"] == {"obs/agentview_rgb": "opengl", "obs/eye_in_hand_rgb": "opengl"}


def test_inspect_checks_an_augmented_output_against_its_own_spec(augmented_v30, tmp_path, capsys) -> None:
    """Without --spec, a LeRobot output of ``aimbot augment`` is checked with the spec of its own columns."""
    assert main(["inspect", str(augmented_v30)]) == 0
    out = capsys.readouterr().out
    assert 'spec aimbot["drawable"]["spec"] (the dataset\'s own): OK' in out
    assert "agentview: declared 'opengl' (flip_vertical), gripper lands in 'opengl'" in out
    # the same output, its record and own spec claiming upright images: the depth says otherwise
    copy = tmp_path / "copy"
    shutil.copytree(augmented_v30, copy)
    info_path = copy / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    record = with_feature_metadata(info)["aimbot"]  # the record inside info, edited in place
    record["image_layout"] = dict.fromkeys(record["image_layout"], "flipud")
    for camera in record["drawable"]["spec"]["cameras"].values():
        camera["orientation"] = "none"
    info_path.write_text(json.dumps(info))
    assert main(["inspect", str(copy)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("aimbot inspect: error: dataset: its own aimbot.drawable.spec does not fit")
    assert "declared image layout 'flipud', but the end-effector lands on the gripper only in layout 'opengl'" in err
