"""The extra cues of aimbot.cues on real robosuite frames: a point is drawn where MuJoCo's own ray cast from the
camera reaches it, and not where the scene (robot, cube, table) hides it."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")
pytest.importorskip("mujoco", reason="mujoco (aimbot[sim]) is not installed")

from simkit import cast_ray, make_env, set_random_arm_pose  # noqa: E402

import aimbot  # noqa: E402
import aimbot.sim as sim  # noqa: E402
from aimbot import Color, CueInputs, CueStack, TrajectoryCue  # noqa: E402

pytestmark = pytest.mark.sim_both
SIZE = 128
MARGIN_M = 0.02  # points this close to the surface the ray hits are not judged (pixel edges, depth rounding)


def test_trajectory_dots_are_drawn_exactly_where_mujoco_rays_see_them() -> None:
    env = make_env("Lift", SIZE, SIZE)
    try:
        env.reset()
        obs = set_random_arm_pose(env, np.random.default_rng(3), spread_rad=0.3)
        views = sim.views_from_obs(env, obs)
        ee = sim.ee_from_obs(obs)
        rng = np.random.default_rng(0)
        free = ee.position + rng.uniform([-0.2, -0.2, -0.3], [0.2, 0.2, 0.1], size=(90, 3))
        cube = np.asarray(obs["cube_pos"])  # resting on the table: points 5-15 cm below its centre are under it
        under = cube + rng.uniform([-0.15, -0.15, -0.15], [0.15, 0.15, -0.05], size=(30, 3))
        points = np.concatenate([free, under])
        dots = CueStack("dots", None, (TrajectoryCue(Color(255, 0, 255), width_px=0.0, dot_radius_px=2.0),))
        judged = {"fixed": 0, "wrist": 0}
        verdicts = {"seen": 0, "hidden": 0}
        for name, view in views.items():
            uv, z = view.camera.project(points)
            eye = view.camera.world_from_cam[:3, 3]
            inside = (z > 0) & (uv[:, 0] > 3) & (uv[:, 0] < SIZE - 4) & (uv[:, 1] > 3) & (uv[:, 1] < SIZE - 4)
            for index in np.flatnonzero(inside):
                offset = points[index] - eye
                hit = cast_ray(env, eye, offset / np.linalg.norm(offset)).distance_m
                seen = hit > np.linalg.norm(offset) + MARGIN_M
                if not seen and hit > np.linalg.norm(offset) - MARGIN_M:
                    continue  # within the margin of a surface: not judged
                # One point per drawing: the history's dot (the end-effector, appended last, gets none).
                inputs = CueInputs(history=points[index : index + 1])
                out = aimbot.draw_cues(view.rgb, view.depth, view.camera, ee, kind=view.kind, style=dots, inputs=inputs)
                column, row = np.round(uv[index]).astype(int)
                assert np.any(out[row, column] != view.rgb[row, column]) == seen, (name, index, hit)
                assert np.any(out != view.rgb) == seen
                judged[view.kind] += 1
                verdicts["seen" if seen else "hidden"] += 1
        assert min(judged.values()) >= 20 and min(verdicts.values()) >= 10, (judged, verdicts)
    finally:
        env.close()
