"""Regenerate the golden images of every style preset (tests/golden/) and docs/images/cues.png.

    python scripts/make_golden.py            # rewrite tests/golden/*.png and docs/images/cues.png

Each golden image of a core style is the synthetic scene of aimbot.synthetic at 200x150 (non-square): the fixed
view with its shooting line beside the wrist view with its reticle, open gripper on the top row and closed
gripper holding an object (finger opening 4 cm) on the bottom row. Each golden image of an extra cue or combined
preset (tests/golden/cues/, docs/images/cues.png) is one row, fixed | wrist, with the pose history and action
chunk of aimbot.synthetic (approach_history, approach_chunk). Review a diff of these images
before committing them: they are what tests/test_golden.py holds the renderer to.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from aimbot import PRESETS, ChunkCue, CueInputs, chunk_positions, draw_cues, reticle, shooting_line
from aimbot.cues import COMBINED_PRESETS, EXTRA_CUES, cue_preset
from aimbot.io import save_png
from aimbot.synthetic import Scene, approach_chunk, approach_history, fixed_camera, gripper_pose, wrist_camera

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "golden"
GOLDEN_SIZE = (200, 150)
CUE_GOLDEN = GOLDEN / "cues"
#: The extra cues alone and the combined presets, each with a golden image.
CUE_NAMES = [*EXTRA_CUES, *COMBINED_PRESETS]


def preset_panel(name: str, width: int, height: int) -> np.ndarray:
    """Fixed | wrist views, open gripper above, closed gripper holding an object below, ``(2H, 2W, 3)``."""
    scene = Scene()
    style = PRESETS[name]
    fixed = fixed_camera(width, height)
    fixed_rgb, fixed_depth = scene.render(fixed)
    rows = []
    for is_open, width_m in ((True, 0.08), (False, 0.04)):
        ee = gripper_pose(is_open=is_open, gripper_width_m=width_m)
        wrist = wrist_camera(ee, width, height)
        wrist_rgb, wrist_depth = scene.render(wrist)
        rows.append(
            np.concatenate(
                [
                    shooting_line(fixed_rgb, fixed_depth, fixed, ee, style=style),
                    reticle(wrist_rgb, wrist_depth, wrist, ee, style=style),
                ],
                axis=1,
            )
        )
    return np.concatenate(rows, axis=0)


def cue_panel(name: str, width: int, height: int) -> np.ndarray:
    """Fixed | wrist views of the stack ``name`` (open gripper, synthetic history and chunk), ``(H, 2W, 3)``.

    Every chunk cue draws the same future positions: the synthetic chunk (metres) in the units its cue reads.
    """
    scene = Scene()
    ee = gripper_pose()
    chunk = approach_chunk()
    for cue in cue_preset(name).extras:
        if isinstance(cue, ChunkCue):
            chunk = (
                chunk_positions(chunk, ee.position, ChunkCue()) if cue.actions == "absolute" else chunk / cue.scale_m
            )
    inputs = CueInputs(history=approach_history(ee), chunk=chunk)
    tiles = []
    for kind, camera in (("fixed", fixed_camera(width, height)), ("wrist", wrist_camera(ee, width, height))):
        rgb, depth = scene.render(camera)
        tiles.append(draw_cues(rgb, depth, camera, ee, kind=kind, style=name, inputs=inputs))
    return np.concatenate(tiles, axis=1)


def two_columns(tiles: list[np.ndarray]) -> np.ndarray:
    """Tiles of one size laid out two per row, an odd last one beside a white tile."""
    if len(tiles) % 2:
        tiles = [*tiles, np.full_like(tiles[0], 255)]
    return np.concatenate([np.concatenate(tiles[i : i + 2], axis=1) for i in range(0, len(tiles), 2)], axis=0)


def main() -> None:
    for name in PRESETS:
        path = save_png(GOLDEN / f"{name}.png", preset_panel(name, *GOLDEN_SIZE))
        print(f"wrote {path.relative_to(ROOT)}")
    for name in CUE_NAMES:
        path = save_png(CUE_GOLDEN / f"{name}.png", cue_panel(name, *GOLDEN_SIZE))
        print(f"wrote {path.relative_to(ROOT)}")
    from PIL import Image, ImageDraw

    cue_tiles = []
    for name in CUE_NAMES:
        panel = Image.fromarray(cue_panel(name, 256, 192))
        ImageDraw.Draw(panel).text((6, 4), name, fill=(255, 255, 255))
        cue_tiles.append(np.asarray(panel))
    print(f"wrote {save_png(ROOT / 'docs' / 'images' / 'cues.png', two_columns(cue_tiles)).relative_to(ROOT)}")


if __name__ == "__main__":
    main()
