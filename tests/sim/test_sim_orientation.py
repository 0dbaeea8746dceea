"""Image orientation: bottom-up OpenGL images, OpenCV images, 180-degree rotations; the cue lands on the
same object pixel in every layout (checked against robosuite's own segmentation rendering)."""

from __future__ import annotations

import numpy as np
import pytest

from aimbot.errors import InputError
from aimbot.sim import compat
from aimbot.sim.orientation import Orientation, from_top_down, to_top_down

# Holds on robosuite 1.4 (LIBERO's, in .venv-libero) and 1.5: runs in both environments.
pytestmark = pytest.mark.sim_both


ORIENTATIONS = [Orientation(c, r) for c in ("opengl", "opencv") for r in (False, True)]


def test_flips_are_exact_and_invertible() -> None:
    image = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)
    assert np.array_equal(to_top_down(image, "opengl"), image[::-1])
    assert np.array_equal(to_top_down(image, "opencv"), image)
    assert np.array_equal(to_top_down(image, "opencv", rotate_180=True), image[::-1, ::-1])
    # LIBERO/openpi: robosuite's bottom-up image rotated by 180 degrees is the top-down image mirrored.
    assert np.array_equal(to_top_down(image, "opengl", rotate_180=True), image[:, ::-1])
    for orientation in ORIENTATIONS:
        assert np.array_equal(orientation.from_top_down(orientation.to_top_down(image)), image)
        assert np.array_equal(from_top_down(to_top_down(image, orientation.image_convention, orientation.rotate_180),
                                            orientation.image_convention, orientation.rotate_180), image)  # fmt: skip


def test_pixel_mapping_agrees_with_array_flips() -> None:
    height, width = 4, 5
    image = np.zeros((height, width), dtype=np.uint8)
    image[1, 3] = 1  # stored pixel (u, v) = (3, 1)
    for orientation in ORIENTATIONS:
        top_down = orientation.to_top_down(image)
        u, v = orientation.pixel_to_top_down(np.array([3.0, 1.0]), width, height)
        assert top_down[int(v), int(u)] == 1, orientation


def test_bad_orientation_names_the_argument() -> None:
    with pytest.raises(InputError, match="image_convention"):
        Orientation("bottom-up")
    with pytest.raises(InputError, match="rotate_180"):
        Orientation("opengl", rotate_180="yes")  # type: ignore[arg-type]


# ------------------------------------------------------------------------------------------- simulator


@pytest.fixture(scope="module")
def lift_above_cube():
    """Lift at 80x64, the cube moved right under the gripper (home pose, pointing down)."""
    pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")
    import mujoco
    from simkit import PANDA_OPEN_QPOS, make_env

    env = make_env("Lift")
    env.reset()
    # robosuite's reset adds initialization noise from an RNG the seed does not fix: pin the home pose exactly.
    robot = env.robots[0]
    model, data = env.sim.model._model, env.sim.data._data
    data.qpos[robot._ref_joint_pos_indexes] = robot.init_qpos
    data.qpos[compat.gripper_joint_pos_indexes(robot)] = PANDA_OPEN_QPOS
    mujoco.mj_forward(model, data)
    ee_pos = np.array(env.sim.data.site_xpos[compat.eef_site_id(env.robots[0])])
    cube_joint = env.cube.joints[0]
    qpos = np.array(env.sim.data.get_joint_qpos(cube_joint))
    qpos[:2] = ee_pos[:2]
    # Reset draws the cube's yaw at random; a fixed 45 degrees keeps the scene (and the ray's stop) the same.
    qpos[3:7] = (np.cos(np.pi / 8), 0.0, 0.0, np.sin(np.pi / 8))  # MuJoCo free joint: wxyz
    env.sim.data.set_joint_qpos(cube_joint, qpos)
    env.sim.forward()
    obs = dict(env._get_observations(force_update=True))
    yield env, obs
    env.close()


def in_orientation(obs: dict, orientation: Orientation, cameras=("agentview", "robot0_eye_in_hand")) -> dict:
    """``obs`` (robosuite's default bottom-up images) re-laid out in ``orientation``."""
    source = Orientation("opengl")
    out = dict(obs)
    for name in cameras:
        for suffix in ("_image", "_depth"):
            out[name + suffix] = np.ascontiguousarray(orientation.from_top_down(source.to_top_down(obs[name + suffix])))
    return out


def segmentation_top_down(env, camera: str, height: int, width: int) -> np.ndarray:
    """robosuite's geom-level segmentation, top-down (its camera_utils flips the bottom-up render).

    Sites are hidden while rendering it: robosuite's invisible grip-site cylinder (alpha 0, so absent from
    RGB and depth) would otherwise cover the gripper axis in the segmentation.
    """
    from robosuite.utils import camera_utils

    sitegroup = env.sim._render_context_offscreen.vopt.sitegroup
    saved = np.array(sitegroup)
    sitegroup[:] = 0
    try:
        seg = camera_utils.get_camera_segmentation(env.sim, camera, height, width)
    finally:
        sitegroup[:] = saved
    assert set(np.unique(seg[..., 0])) <= {-1, 5}  # background or mjOBJ_GEOM
    return seg[..., 1]


def test_cue_lands_on_same_cube_pixel_in_every_orientation(lift_above_cube) -> None:
    import aimbot
    import aimbot.sim as sim

    env, obs = lift_above_cube
    height, width = obs["agentview_image"].shape[:2]
    cube_geoms = {env.sim.model.geom_name2id(name) for name in env.cube.visual_geoms + env.cube.contact_geoms}
    results = {}
    for orientation in ORIENTATIONS:
        laid_out = in_orientation(obs, orientation)
        augmented = sim.augment_obs(env, laid_out, orientation=orientation)
        for key in laid_out:  # untouched keys are the same objects
            if key not in ("agentview_image", "robot0_eye_in_hand_image"):
                assert augmented[key] is laid_out[key]
        results[orientation] = {
            c: orientation.to_top_down(augmented[f"{c}_image"]) for c in ("agentview", "robot0_eye_in_hand")
        }
        # The wrist reticle (symmetric about its centre): the centroid of the pixels it changed, found in the
        # stored (oriented) image and mapped to top-down, is on the cube.
        changed = np.any(augmented["robot0_eye_in_hand_image"] != laid_out["robot0_eye_in_hand_image"], axis=-1)
        rows, cols = np.nonzero(changed)
        assert len(rows) > 0, orientation
        u, v = orientation.pixel_to_top_down(np.array([cols.mean(), rows.mean()]), width, height)
        seg = segmentation_top_down(env, "robot0_eye_in_hand", height, width)
        assert seg[int(round(v)), int(round(u))] in cube_geoms, orientation
        # The fixed camera's shooting line stops at the cube: its last visible point hovers just above the
        # cube's top face, which is ~3 px wide here, so it may project one pixel past the face's edge.
        view = sim.views_from_obs(env, laid_out, {"agentview": "fixed"}, orientation)["agentview"]
        stop = aimbot.trace(view.depth, view.camera, sim.ee_from_obs(obs)).stop_uv
        seg = segmentation_top_down(env, "agentview", height, width)
        row, col = int(round(stop[1])), int(round(stop[0]))
        assert set(seg[row - 1 : row + 2, col - 1 : col + 2].ravel()) & cube_geoms, orientation
    reference = results[ORIENTATIONS[0]]
    for orientation, images in results.items():
        for camera, image in images.items():
            assert np.array_equal(image, reference[camera]), (orientation, camera)
        assert not np.array_equal(
            images["robot0_eye_in_hand"], Orientation().to_top_down(obs["robot0_eye_in_hand_image"])
        )


def test_robosuite_opencv_convention_matches_flipped_opengl(lift_above_cube) -> None:
    """An env built with ``macros.IMAGE_CONVENTION = "opencv"`` renders the flipped images, and the cue drawn
    with ``Orientation("opencv")`` is the flipped cue of the default env."""
    from robosuite import macros
    from simkit import make_env

    import aimbot.sim as sim

    env, obs = lift_above_cube
    previous = macros.IMAGE_CONVENTION
    macros.IMAGE_CONVENTION = "opencv"
    try:
        opencv_env = make_env("Lift")
        opencv_env.reset()
    finally:
        macros.IMAGE_CONVENTION = previous
    try:
        # Same scene: robosuite draws the cube's size at random on every hard reset, so copy the sizes.
        for field in ("geom_size", "geom_rbound", "geom_aabb"):
            getattr(opencv_env.sim.model._model, field)[:] = getattr(env.sim.model._model, field)
        opencv_env.sim.set_state_from_flattened(env.sim.get_state().flatten())
        opencv_env.sim.forward()
        opencv_obs = dict(opencv_env._get_observations(force_update=True))
        for camera in ("agentview", "robot0_eye_in_hand"):
            assert np.array_equal(opencv_obs[f"{camera}_image"], obs[f"{camera}_image"][::-1])
        got = sim.augment_obs(opencv_env, opencv_obs, orientation=Orientation("opencv"))
        want = sim.augment_obs(env, obs, orientation=Orientation("opengl"))
        for camera in ("agentview", "robot0_eye_in_hand"):
            assert np.array_equal(got[f"{camera}_image"], want[f"{camera}_image"][::-1])
    finally:
        opencv_env.close()


def test_layout_self_check_finds_where_the_gripper_is(lift_above_cube) -> None:
    """From depth, camera and end-effector: only the true layout puts the projected end-effector on the
    gripper; declaring another one raises an error naming the true one."""
    from simkit import HEIGHT, WIDTH

    import aimbot.sim as sim
    from aimbot.errors import InputError
    from aimbot.sim.obs import check_obs_layout
    from aimbot.sim.orientation import (
        IMAGE_LAYOUTS,
        check_layout,
        gripper_points,
        image_layout,
        layouts_matching_gripper,
    )

    env, obs = lift_above_cube
    views = {"agentview": "fixed", "robot0_eye_in_hand": "wrist"}
    camera = sim.camera_from_sim(env.sim, "agentview", WIDTH, HEIGHT)
    depth = sim.metric_depth(obs["agentview_depth"], sim=env.sim)
    ee = sim.ee_from_obs(obs)
    errors = layouts_matching_gripper(depth, camera, gripper_points(ee))
    found = check_obs_layout(env, obs, Orientation("opengl"), views)["agentview"]
    # The home pose has the gripper on the image's centre column: a left-right mirror cannot be told apart.
    assert "opengl" in found and set(found) <= {"opengl", "flipud_rot180"}, errors
    for wrong in ("flipud", "rot180"):  # rows reversed: the gripper points land on the table or the wall
        with pytest.raises(InputError, match=rf"declared image layout '{wrong}'.*only in layout .*'opengl'"):
            check_obs_layout(env, obs, image_layout(wrong), views)
    # The same depth laid out as the official AimBot pipeline feeds it (np.flipud) is found as "flipud".
    flipped = check_layout(np.flipud(depth), camera, ee, "flipud")
    assert "flipud" in flipped and "opengl" not in flipped
    with pytest.raises(InputError, match="declared image layout 'opengl'"):
        check_layout(np.flipud(depth), camera, ee, "opengl")
    assert set(IMAGE_LAYOUTS) == {"opengl", "flipud", "rot180", "flipud_rot180"}
