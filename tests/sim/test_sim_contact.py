"""The cues at contact and while holding, in robosuite's Lift scene driven by the demo's scripted grasp.

The episode (approach, descend onto the cube, close, lift it ~13 cm) is stepped once for the module; each
test reads the recorded frames. The cues are drawn on black images of the same size, so a drawn pixel's
colour is the cue's colour scaled by its anti-aliasing coverage.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pytest

pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")
pytest.importorskip("mujoco", reason="mujoco (aimbot[sim]) is not installed")

from simkit import make_env  # noqa: E402

import aimbot  # noqa: E402
import aimbot.sim as sim  # noqa: E402
from aimbot.sim.demo import OpenAs, ScriptedGrasp, object_position  # noqa: E402
from aimbot.style import BLUE, DEFAULT_STYLE, PURPLE  # noqa: E402

# Large enough for sub-pixel strokes to keep their hue: sizes scale by min(H, W) / 256 = 0.375.
WIDTH, HEIGHT = 128, 96
SCALE = min(WIDTH, HEIGHT) / DEFAULT_STYLE.reference_size_px
STEPS = 55  # the script lifts the cube from step ~37: 11 cm up by step ~48, 13 cm by step 55
CAMERAS = {"agentview": "fixed", "robot0_eye_in_hand": "wrist"}


@dataclass(frozen=True)
class Frame:
    """One step of the scripted episode: the controller's phase, the cube's lift and both views."""

    phase: str
    cube_lift_m: float
    ee: Any
    views: dict[str, Any]


@pytest.fixture(scope="module")
def episode() -> list[Frame]:
    env = make_env("Lift", WIDTH, HEIGHT, cameras=tuple(CAMERAS))
    try:
        obs = env.reset()
        table_z = object_position(obs)[2]
        controller = ScriptedGrasp()
        frames = []
        for _ in range(STEPS + 1):
            ee = sim.ee_from_obs(obs, open_rule=OpenAs(controller.gripper_open))
            views = sim.views_from_obs(env, obs, CAMERAS)
            frames.append(Frame(controller.phase, float(object_position(obs)[2] - table_z), ee, views))
            obs, _, _, _ = env.step(controller(obs))
    finally:
        env.close()
    return frames


def drawn(view: Any, ee: Any, style: aimbot.Style = DEFAULT_STYLE) -> np.ndarray:
    """The view's cue drawn on a black image: ``(H, W, 3)`` uint8."""
    black = np.zeros_like(view.rgb)
    draw = aimbot.shooting_line if view.kind == "fixed" else aimbot.reticle
    return draw(black, view.depth, view.camera, ee, style=style)


def hue_matches(pixels: np.ndarray, color: aimbot.Color, tolerance: float = 0.15) -> np.ndarray:
    """``(N,)`` whether each ``(N, 3)`` pixel is ``color`` times some coverage (channels in proportion)."""
    reference = np.asarray(color.as_rgb(), float)
    scale = pixels.astype(float) @ reference / (reference @ reference)
    return np.all(np.abs(pixels - scale[:, None] * reference) <= tolerance * 255 * scale[:, None] + 2, axis=1)


def lifted(episode: list[Frame], above_m: float = 0.05) -> list[Frame]:
    frames = [f for f in episode if f.phase == "lift" and f.cube_lift_m > above_m]
    assert len(frames) >= 5, f"the scripted grasp did not lift the cube {above_m} m"
    return frames


def test_closed_gripper_line_appears_while_the_cube_is_lifted(episode: list[Frame]) -> None:
    """The grip site sits inside the held cube, whose face is 2.5-3 cm in front of it in agentview: the
    end-effector still counts as visible (5 cm slack) and the blue dot marks it. While the cube is carried
    high (from ~11 cm), the purple line runs from under the cube down towards the table (closed gripper:
    every visible span of the ray). Lower down, the cube itself hides the ray under it from agentview
    for about the march's tolerance (10 points), so the line comes and goes there (FindStopPoint)."""
    carried = 0
    for frame in lifted(episode):
        view = frame.views["agentview"]
        assert not frame.ee.is_open
        result = aimbot.trace(view.depth, view.camera, frame.ee, kind="fixed")
        assert result.start_visible, f"lift {frame.cube_lift_m:.3f} m: the end-effector counts as hidden"
        image = drawn(view, frame.ee)
        centre = image[int(round(result.start_uv[1])), int(round(result.start_uv[0]))][None]
        assert hue_matches(centre, BLUE).all()
        if frame.cube_lift_m < 0.11:
            continue
        carried += 1
        assert result.distance_m > 0.05  # the ray is seen again below the cube, down towards the table
        ys, xs = np.nonzero(image.any(axis=-1))
        from_ee = np.hypot(xs - result.start_uv[0], ys - result.start_uv[1])
        dot_px = DEFAULT_STYLE.dot_radius_px * SCALE
        line = image[ys, xs][from_ee > dot_px + 2]
        assert len(line) >= 5, "no closed-gripper line beyond the end-effector dot"
        assert hue_matches(line, PURPLE).mean() > 0.9
    assert carried >= 5, "the scripted grasp did not carry the cube 11 cm up"


def reticle_arm_px(image: np.ndarray, centre: np.ndarray) -> float:
    """Reach of the drawn reticle from ``centre`` along its row (the horizontal arms), pixels."""
    row = image[int(round(centre[1]))].any(axis=-1)
    return float(np.abs(np.flatnonzero(row) - centre[0]).max())


def test_reticle_is_largest_while_holding_the_cube(episode: list[Frame]) -> None:
    """Seen from the wrist camera the cube's top face is ~1.7 cm in front of the grip site: no ray point is
    visible, the stop point is the end-effector at distance 0, and the arms are the longest."""
    longest = DEFAULT_STYLE.reticle_max_length_px * SCALE
    for frame in lifted(episode):
        view = frame.views["robot0_eye_in_hand"]
        result = aimbot.trace(view.depth, view.camera, frame.ee, kind="wrist")
        assert result.start_visible and result.surface_at_origin and result.distance_m == 0.0
        assert reticle_arm_px(drawn(view, frame.ee), result.stop_uv) == pytest.approx(longest, abs=1.0)


def test_reticle_grows_down_to_contact(episode: list[Frame]) -> None:
    """Approaching and descending onto the cube, then closing on it: the arms follow the paper's rule in
    the traced distance all the way, longest at contact (distance 0, the first ray point hidden) rather
    than falling back to the shortest."""
    style = DEFAULT_STYLE
    shortest, longest = style.reticle_min_length_px * SCALE, style.reticle_max_length_px * SCALE
    contact = 0
    for frame in episode:
        if frame.phase not in ("approach", "descend", "grasp"):
            continue
        view = frame.views["robot0_eye_in_hand"]
        result = aimbot.trace(view.depth, view.camera, frame.ee, kind="wrist")
        assert result.start_visible
        contact += result.surface_at_origin
        nearness = max(style.max_surface_distance_m - result.distance_m, 0.0) / style.max_surface_distance_m
        expected = shortest + nearness * (longest - shortest)
        arm = reticle_arm_px(drawn(view, frame.ee), result.stop_uv)
        assert arm == pytest.approx(expected, abs=1.0), (frame.phase, result.distance_m)
    assert contact >= 5, "the gripper never reached the cube"
