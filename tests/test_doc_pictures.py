"""The pictures of README.md and docs/: every one referenced exists, every one scripts/make_doc_pictures.py makes
is shown somewhere, and the gallery it lays out has a label per row and no empty cell."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import make_doc_pictures  # noqa: E402

from aimbot import PRESETS, View  # noqa: E402
from aimbot.synthetic import Scene, fixed_camera, gripper_pose, wrist_camera  # noqa: E402

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
IMAGE_LINK = re.compile(r"!\[[^\]]*\]\(([^)\s]+)\)")


def image_links() -> dict[Path, Path]:
    """Every image a Markdown file of the project shows, resolved against that file's folder -> the file."""
    links = {}
    for doc in DOCS:
        for target in IMAGE_LINK.findall(doc.read_text()):
            links[(doc.parent / target).resolve()] = doc
    return links


def test_every_image_shown_exists() -> None:
    missing = [f"{doc.relative_to(ROOT)} -> {path}" for path, doc in image_links().items() if not path.is_file()]
    assert not missing


@pytest.mark.parametrize("name", sorted(make_doc_pictures.PICTURES))
def test_every_made_picture_is_shown(name: str) -> None:
    path = make_doc_pictures.IMAGES / make_doc_pictures.FILES[name]
    assert path.is_file(), f"{path} missing: run scripts/make_doc_pictures.py {name}"
    assert path.resolve() in image_links(), f"{path.name} is made but no README/docs page shows it"


def test_demo_animation_is_animated() -> None:
    with Image.open(make_doc_pictures.IMAGES / "demo.gif") as gif:
        assert gif.is_animated and gif.n_frames >= 20


def synthetic_frames() -> list[make_doc_pictures.Frame]:
    """The open and the closed frame of aimbot.synthetic's scene, as the gallery takes them."""
    scene, frames = Scene(), []
    for is_open, width_m in ((True, 0.08), (False, 0.04)):
        ee = gripper_pose(is_open=is_open, gripper_width_m=width_m)
        views = {}
        for name, kind, camera in (("agentview", "fixed", fixed_camera(96, 72)),
                                   ("robot0_eye_in_hand", "wrist", wrist_camera(ee, 96, 72))):  # fmt: skip
            views[name] = View(*scene.render(camera), camera, kind)
        frames.append(make_doc_pictures.Frame(views, ee))
    return frames


def test_gallery_labels_every_row_and_fills_every_cell() -> None:
    frames = synthetic_frames()
    raw = make_doc_pictures.preset_row(frames, None)
    rows = [("raw (no cues)", raw)] + [(name, make_doc_pictures.preset_row(frames, name)) for name in PRESETS]
    picture = make_doc_pictures.gallery(rows, make_doc_pictures.COLUMNS)
    header = picture.shape[0] - len(rows) * (raw.shape[0] + 4)
    tile_height, tile_width = raw.shape[0], raw.shape[1] // 4
    for index, (name, row) in enumerate(rows):
        top = header + index * (tile_height + 4) + 4
        drawn = picture[top : top + tile_height]
        assert not np.array_equal(drawn[:20, :60], row[:20, :60]), f"row {name!r} has no label"
        for column in range(4):
            tile = drawn[:, column * tile_width : (column + 1) * tile_width]
            assert tile.std() > 5, f"row {name!r}, column {column}: an empty cell"
        if name != "raw (no cues)":
            assert not np.array_equal(row, raw), f"preset {name!r} drew nothing"
    assert picture[:header].min() < 128, "the column header strip has no text"
