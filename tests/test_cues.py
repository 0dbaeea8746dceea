"""The extra cues of aimbot.cues (trajectory, base-frame axes, action-chunk preview) and their composition with
the core shooting line / reticle: geometry, occlusion, fading, strict input, presets, the CLI."""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import aimbot
from aimbot import (
    PRESETS,
    AxesCue,
    Camera,
    ChunkCue,
    Color,
    CueInputs,
    CueStack,
    EndEffector,
    InputError,
    Occlusion,
    TrajectoryCue,
    View,
    annotate,
    augment,
    chunk_positions,
    draw_cues,
    draw_cues_inplace,
    reticle,
    shooting_line,
)
from aimbot.cues import COMBINED_PRESETS, CUE_PRESETS, EXTRA_CUES, cue_preset
from aimbot.errors import InputTypeError
from aimbot.geometry import euler_to_matrix, rigid_transform
from aimbot.synthetic import approach_chunk, approach_history, gripper_pose

sys.path.insert(0, str(Path(__file__).parent))  # the fuzz helpers of the core's property tests
from test_fuzz import FUZZ, NAMED, call_checked, camera_arrays, make_depth  # noqa: E402

WHITE = Color(255, 255, 255)


def alone(*extras) -> CueStack:
    return CueStack("test", None, tuple(extras))


def changed(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(H, W)`` pixels that differ."""
    return np.any(a != b, axis=-1)


def pixel(camera: Camera, point) -> tuple[int, int]:
    uv, _ = camera.project(np.asarray(point, dtype=float)[None])
    u, v = np.round(uv[0]).astype(int)
    return int(v), int(u)


def neighbourhood(mask: np.ndarray, row: int, column: int, radius: int = 1) -> bool:
    return bool(mask[row - radius : row + radius + 1, column - radius : column + radius + 1].any())


# -- composition with the core ------------------------------------------------------------------------------


@pytest.mark.parametrize("name", list(PRESETS))
def test_a_core_style_alone_draws_exactly_the_core_cue(fixed_view, wrist_view, name):
    ee = gripper_pose(is_open=False, gripper_width_m=0.04)
    for kind, (rgb, depth, camera), core in (("fixed", fixed_view, shooting_line), ("wrist", wrist_view, reticle)):
        expected = core(rgb, depth, camera, ee, style=PRESETS[name])
        assert np.array_equal(draw_cues(rgb, depth, camera, ee, kind=kind, style=name), expected)
        assert np.array_equal(draw_cues(rgb, depth, camera, ee, kind=kind, style=PRESETS[name]), expected)


def test_annotate_is_deprecated_into_augment_with_the_same_pixels(fixed_view, wrist_view, ee_open):
    views = {"front": View(*fixed_view, "fixed"), "wrist": View(*wrist_view, "wrist")}
    expected = augment(views, ee_open, style="bullseye")
    with pytest.warns(DeprecationWarning, match=r"aimbot.annotate\(\) is deprecated; call aimbot.augment"):
        result = annotate(views, ee_open, "bullseye")
    for name in views:
        assert np.array_equal(result.images[name], expected.images[name])
        assert result.traces[name].last_visible == expected.traces[name].last_visible


def test_the_core_cue_is_drawn_on_top_of_the_extras_and_unchanged_elsewhere(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    inputs = CueInputs(history=approach_history(ee_open), chunk=approach_chunk())
    core = shooting_line(rgb, depth, camera, ee_open)
    extras = draw_cues(rgb, depth, camera, ee_open, kind="fixed", style="trajectory+axes+chunk", inputs=inputs)
    both = draw_cues(rgb, depth, camera, ee_open, kind="fixed", style="default+trajectory+axes+chunk", inputs=inputs)
    line = changed(core, rgb)
    style = PRESETS["default"]
    opaque = np.zeros_like(line)
    for color in (style.line_open, style.dot_open):
        opaque |= np.all(core == color.as_rgb(), axis=-1)
    assert opaque.sum() > 50
    assert np.array_equal(both[opaque], core[opaque])  # the core cue covers the extras
    assert np.array_equal(both[~line], extras[~line])  # every other pixel, as the extras draw them
    assert changed(both[line], extras[line]).any()
    assert changed(extras, rgb).sum() > 200


def test_annotate_draws_every_view_and_leaves_the_inputs_alone(fixed_view, wrist_view, ee_open):
    views = {"front": View(*fixed_view, "fixed"), "wrist": View(*wrist_view, "wrist")}
    before = {name: view.rgb.copy() for name, view in views.items()}
    inputs = CueInputs(history=approach_history(ee_open), chunk=approach_chunk())
    result = augment(views, ee_open, style="default+trajectory+chunk", inputs=inputs)
    for name, view in views.items():
        assert np.array_equal(view.rgb, before[name])
        alone_view = draw_cues(
            view.rgb, view.depth, view.camera, ee_open, kind=view.kind, style="default+trajectory+chunk", inputs=inputs
        )
        assert np.array_equal(result.images[name], alone_view)
    bad = {"front": views["front"], "broken": View(np.zeros((5, 5, 3), np.uint8), fixed_view[1], fixed_view[2])}
    lenient = augment(bad, ee_open, style="default+trajectory", inputs=inputs, strict=False)
    assert set(lenient.errors) == {"broken"} and lenient.errors["broken"].startswith("rgb:")
    with pytest.raises(InputError, match=r"^views\['broken'\]: rgb:"):
        augment(bad, ee_open, style="default+trajectory", inputs=inputs)


def test_the_inplace_variant_draws_into_the_image_and_returns_the_core_trace(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    inputs = CueInputs(history=approach_history(ee_open))
    image = rgb.copy()
    trace = draw_cues_inplace(image, depth, camera, ee_open, kind="fixed", style="default+trajectory", inputs=inputs)
    assert np.array_equal(
        image, draw_cues(rgb, depth, camera, ee_open, kind="fixed", style="default+trajectory", inputs=inputs)
    )
    assert trace is not None and trace.last_visible == aimbot.trace(depth, camera, ee_open).last_visible
    assert (
        draw_cues_inplace(rgb.copy(), depth, camera, ee_open, kind="fixed", style="trajectory", inputs=inputs) is None
    )


# -- trajectory ---------------------------------------------------------------------------------------------


def behind_the_box(camera: Camera) -> np.ndarray:
    """A world point the box hides from ``camera``: just beyond the box (2 cm above the table) on the camera's ray
    through a point in the box."""
    eye = camera.world_from_cam[:3, 3]
    inside = np.array([0.06, 0.0, 0.06])
    return inside + 0.07 * (inside - eye) / np.linalg.norm(inside - eye)


def test_the_trajectory_is_hidden_behind_the_box_unless_occlusion_is_off(fixed_view):
    rgb, depth, camera = fixed_view
    hidden = behind_the_box(camera)
    side = np.array([0.0, 0.0, 0.0]) + hidden
    side[0] += 0.2  # 20 cm along +x: beside the box, in free space over the table
    ee = EndEffector(side, [0, 0, 0, 1], True, "xyzw")
    inputs = CueInputs(history=[hidden])
    occluded = draw_cues(
        rgb, depth, camera, ee, kind="fixed", style=alone(TrajectoryCue(oldest_opacity=1.0)), inputs=inputs
    )
    through = draw_cues(
        rgb,
        depth,
        camera,
        ee,
        kind="fixed",
        style=alone(TrajectoryCue(oldest_opacity=1.0, occlusion=None)),
        inputs=inputs,
    )
    row, column = pixel(camera, hidden)
    assert not neighbourhood(changed(occluded, rgb), row, column, 3)
    assert neighbourhood(changed(through, rgb), row, column, 1)
    row, column = pixel(camera, side)
    assert neighbourhood(changed(occluded, rgb), row, column, 1)


def test_the_trajectory_fades_with_age_and_keeps_the_last_points(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    oldest, newest = ee_open.position + [0.0, -0.15, 0.08], ee_open.position
    history = np.linspace(oldest, newest, 30)[:-1]
    white = alone(TrajectoryCue(color=WHITE, width_px=4.0))
    out = draw_cues(rgb, depth, camera, ee_open, kind="fixed", style=white, inputs=CueInputs(history=history)).astype(
        int
    )

    def brightness(point) -> int:
        row, column = pixel(camera, point)
        return int(out[row - 1 : row + 2, column - 1 : column + 2].sum(axis=-1).max())

    assert brightness(history[2]) < brightness(history[-3]) - 150
    short = alone(TrajectoryCue(color=WHITE, width_px=4.0, max_points=5))
    cut = draw_cues(rgb, depth, camera, ee_open, kind="fixed", style=short, inputs=CueInputs(history=history))
    row, column = pixel(camera, history[2])
    assert not neighbourhood(changed(cut, rgb), row, column, 2)
    assert changed(cut, rgb).any()


def test_pose_history_keeps_the_latest_positions_oldest_first():
    history = aimbot.PoseHistory(3)
    assert history.positions().shape == (0, 3) and len(history) == 0
    for x in range(5):
        history.push(EndEffector([float(x), 0.0, 0.0], [0, 0, 0, 1], True, "xyzw"))
        kept = history.positions()[:, 0]
        assert list(kept) == [float(i) for i in range(max(0, x - 2), x + 1)]
    history.positions()[0, 0] = 99.0  # a copy
    assert history.positions()[0, 0] == 2.0 and len(history) == 3
    history.clear()
    assert len(history) == 0
    with pytest.raises(InputError, match="^length: is 0"):
        aimbot.PoseHistory(0)
    with pytest.raises(InputError, match="^ee: holds 2 frames"):
        history.push(EndEffector(np.zeros((2, 3)), np.tile([0.0, 0, 0, 1], (2, 1)), np.ones(2, bool), "xyzw"))
    with pytest.raises(InputTypeError, match="^ee: is a ndarray"):
        history.push(np.zeros(3))


def test_an_empty_history_draws_nothing(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    out = draw_cues(
        rgb, depth, camera, ee_open, kind="fixed", style="trajectory", inputs=CueInputs(history=np.empty((0, 3)))
    )
    assert np.array_equal(out, rgb)


# -- axes ---------------------------------------------------------------------------------------------------


def test_the_axes_run_along_the_base_frame_axes_in_their_colours(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    cue = AxesCue(length_m=0.08, width_px=3.0)
    origin = ee_open.position
    for world_from_base in (None, rigid_transform(euler_to_matrix([0.0, 0.0, 90.0], degrees=True), [1.0, 2.0, 3.0])):
        inputs = CueInputs(world_from_base=world_from_base)
        out = draw_cues(rgb, depth, camera, ee_open, kind="fixed", style=alone(cue), inputs=inputs)
        rotation = np.eye(3) if world_from_base is None else world_from_base[:3, :3]
        for axis, color in enumerate(cue.colors):
            row, column = pixel(camera, origin + 0.06 * rotation[:, axis])
            patch = out[row - 1 : row + 2, column - 1 : column + 2].reshape(-1, 3).astype(int)
            assert np.abs(patch - color.as_rgb()).sum(axis=-1).min() < 40, (axis, world_from_base is None)


def test_the_axes_are_drawn_on_the_wrist_view_too(wrist_view, ee_open):
    rgb, depth, camera = wrist_view
    out = draw_cues(rgb, depth, camera, ee_open, kind="wrist", style="default+axes")
    assert changed(out, reticle(rgb, depth, camera, ee_open)).sum() > 50


# -- chunk --------------------------------------------------------------------------------------------------


def test_delta_actions_integrate_from_the_end_effector_in_the_base_frame():
    base = rigid_transform(euler_to_matrix([0.0, 0.0, 90.0], degrees=True), [0.5, 0.0, 0.0])
    actions = np.array([[1.0, 0.0, 0.0, 9, 9], [1.0, 0.0, 0.0, 9, 9], [0.0, 0.0, 1.0, 9, 9]])
    positions = chunk_positions(actions, [0.1, 0.2, 0.3], ChunkCue(scale_m=0.05), base)
    # base +x is world +y; base +z is world +z; the translation of the base plays no part in deltas
    np.testing.assert_allclose(positions, [[0.1, 0.25, 0.3], [0.1, 0.3, 0.3], [0.1, 0.3, 0.35]], atol=1e-12)
    absolute = chunk_positions(actions, [0.1, 0.2, 0.3], ChunkCue(actions="absolute"), base)
    np.testing.assert_allclose(absolute, [[0.5, 1.0, 0.0], [0.5, 1.0, 0.0], [0.5, 0.0, 1.0]], atol=1e-12)


def test_a_delta_chunk_and_its_absolute_positions_draw_the_same_preview(fixed_view, wrist_view, ee_open):
    delta = approach_chunk()
    positions = chunk_positions(delta, ee_open.position, ChunkCue())
    for kind, (rgb, depth, camera) in (("fixed", fixed_view), ("wrist", wrist_view)):
        by_delta = draw_cues(
            rgb, depth, camera, ee_open, kind=kind, style="chunk_osc", inputs=CueInputs(chunk=delta / 0.05)
        )
        by_position = draw_cues(
            rgb, depth, camera, ee_open, kind=kind, style="chunk_absolute", inputs=CueInputs(chunk=positions)
        )
        assert changed(by_delta, rgb).sum() > 30
        assert np.abs(by_delta.astype(int) - by_position).max() <= 2  # rounding of the summed positions


def test_the_chunk_ends_fading_with_a_dot_at_each_step(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    positions = chunk_positions(approach_chunk(), ee_open.position, ChunkCue())
    cue = ChunkCue(actions="absolute", color=WHITE, width_px=0.0, dot_radius_px=3.0, last_opacity=0.2)
    out = draw_cues(
        rgb, depth, camera, ee_open, kind="fixed", style=alone(cue), inputs=CueInputs(chunk=positions)
    ).astype(int)
    first, last = pixel(camera, positions[0]), pixel(camera, positions[-1])
    assert out[first].sum() > rgb[first].astype(int).sum() + 150
    assert 0 < out[last].sum() - rgb[last].astype(int).sum() < 200


# -- presets ------------------------------------------------------------------------------------------------


def test_presets_combine_by_name():
    stack = cue_preset("bullseye+trajectory+axes")
    assert stack.style is PRESETS["bullseye"]
    assert stack.extras == (EXTRA_CUES["trajectory"][0], EXTRA_CUES["axes"][0])
    assert cue_preset("bullseye+trajectory+axes") is stack  # cached: its kernel parameters too
    assert CueStack.resolve("default+chunk") is CUE_PRESETS["default+chunk"]
    assert cue_preset("axes").style is None
    combined = CUE_PRESETS["default"] + CUE_PRESETS["trajectory"]
    assert combined.style is PRESETS["default"] and combined.extras == CUE_PRESETS["default+trajectory"].extras
    for name in COMBINED_PRESETS:
        assert all(part in PRESETS or part in EXTRA_CUES for part in name.split("+"))


@pytest.mark.parametrize(
    "name, message",
    [
        ("default+bullseye", "style: is 'default\\+bullseye': it names more than one core style"),
        ("default+trajectory+trajectory", "names a cue twice"),
        ("default+path", "names 'path', neither a style preset nor an extra cue"),
        ("", "names '', neither"),
    ],
)
def test_bad_combinations_are_rejected(name, message):
    with pytest.raises(InputError, match=message):
        cue_preset(name)


def test_two_core_styles_do_not_add():
    with pytest.raises(InputError, match="other: has the core style 'bullseye' besides 'default'"):
        CUE_PRESETS["default"] + CUE_PRESETS["bullseye"]


# -- strict input -------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "make, error, message",
    [
        (lambda: CueInputs(history=[[0.0, 0.0]]), InputError, r"^history: has shape \(1, 2\)"),
        (lambda: CueInputs(history=[0.0, 0.0, 0.0]), InputError, r"^history: has shape \(3,\); pass past positions"),
        (lambda: CueInputs(history=[[0.0, np.nan, 0.0]]), InputError, "^history: contains NaN"),
        (lambda: CueInputs(history="path.npy"), InputError, "^history: has dtype"),
        (lambda: CueInputs(chunk=np.zeros((4, 2))), InputError, r"^chunk: has shape \(4, 2\)"),
        (lambda: CueInputs(chunk=np.zeros(7)), InputError, r"^chunk: has shape \(7,\)"),
        (lambda: CueInputs(world_from_base=np.eye(4) * 2), InputError, "^world_from_base: is not a rigid"),
        (lambda: CueInputs(world_from_base=np.tile(np.eye(4), (2, 1, 1))), InputError, "^world_from_base: has shape"),
        (lambda: TrajectoryCue(width_px=-1), InputError, r"^TrajectoryCue.width_px: is -1"),
        (lambda: TrajectoryCue(oldest_opacity=1.5), InputError, "^TrajectoryCue.oldest_opacity: is 1.5"),
        (lambda: TrajectoryCue(max_points=0), InputError, "^TrajectoryCue.max_points: is 0"),
        (lambda: TrajectoryCue(color=(1, 2, 3)), InputTypeError, "^TrajectoryCue.color: is a tuple"),
        (lambda: TrajectoryCue(occlusion=True), InputTypeError, "^TrajectoryCue.occlusion: is a bool"),
        (lambda: AxesCue(length_m=0), InputError, "^AxesCue.length_m: is 0"),
        (lambda: AxesCue(colors=(WHITE,)), InputError, r"^AxesCue.colors: holds 1 colours"),
        (lambda: AxesCue(reference_size_px=0), InputError, "^AxesCue.reference_size_px: is 0"),
        (lambda: ChunkCue(actions="relative"), InputError, "^ChunkCue.actions: is 'relative'"),
        (lambda: ChunkCue(scale_m=float("inf")), InputError, "^ChunkCue.scale_m: is inf"),
        (lambda: ChunkCue(last_opacity="0.5"), InputTypeError, "^ChunkCue.last_opacity: is a str"),
        (lambda: Occlusion(step_m=1e-6), InputError, "^Occlusion.step_m: is 1e-06"),
        (lambda: Occlusion(holes="skip"), InputError, "^Occlusion.holes: is 'skip'"),
        (lambda: CueStack("x", "default"), InputTypeError, "^CueStack.style: is a str"),
        (lambda: CueStack("x", None, [TrajectoryCue()]), InputTypeError, "^CueStack.extras: is a list"),
        (lambda: CueStack("x", None, (PRESETS["default"],)), InputTypeError, r"^CueStack.extras\[0\]: is a Style"),
        (lambda: CueStack.resolve(3), InputTypeError, "^style: is a int"),
    ],
)
def test_bad_values_are_rejected_naming_the_argument(make, error, message):
    with pytest.raises(error, match=message):
        make()


@pytest.mark.parametrize(
    "cues, inputs, message",
    [
        ("default+trajectory", None, "^inputs.history: is None but the cues draw a trajectory"),
        ("chunk", CueInputs(history=np.zeros((2, 3))), "^inputs.chunk: is None but the cues preview an action chunk"),
        ("axes", {"history": []}, "^inputs: is a dict"),
        ("grasp_sense+axes", None, "^ee.gripper_width_m: is None but the style senses grasps"),
    ],
)
def test_missing_data_raises_before_any_pixel_changes(fixed_view, ee_open, cues, inputs, message):
    rgb, depth, camera = fixed_view
    image = rgb.copy()
    with pytest.raises(InputError, match=message):
        draw_cues_inplace(
            image,
            depth,
            camera,
            EndEffector(ee_open.position, ee_open.quat, True, ee_open.quat_order),
            kind="fixed",
            style=cues,
            inputs=inputs,
        )
    assert np.array_equal(image, rgb)


def test_view_checks_are_the_core_ones(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    inputs = CueInputs(history=np.zeros((2, 3)))
    with pytest.raises(InputError, match="^rgb: is read-only"):
        read_only = rgb.copy()
        read_only.setflags(write=False)
        draw_cues_inplace(read_only, depth, camera, ee_open, kind="fixed", style="trajectory", inputs=inputs)
    with pytest.raises(InputError, match="^depth: is 319x240"):
        draw_cues(rgb, depth[:, 1:], camera, ee_open, kind="fixed", style="trajectory", inputs=inputs)
    with pytest.raises(InputError, match="^kind: is 'side'"):
        draw_cues(rgb, depth, camera, ee_open, kind="side", style="trajectory", inputs=inputs)
    with pytest.raises(InputTypeError, match="camera and ee are swapped"):
        draw_cues(rgb, depth, ee_open, camera, kind="fixed", style="trajectory", inputs=inputs)
    two = EndEffector(np.zeros((2, 3)), np.tile([0.0, 0, 0, 1], (2, 1)), np.ones(2, bool), "xyzw")
    with pytest.raises(InputError, match="^camera/ee: carry a frame axis"):
        draw_cues(rgb, depth, camera, two, kind="fixed", style="trajectory", inputs=inputs)


def test_inputs_are_copied_and_read_only():
    history = np.zeros((3, 3))
    inputs = CueInputs(history=history)
    history[0, 0] = 1.0
    assert inputs.history[0, 0] == 0.0 and not inputs.history.flags.writeable


def test_non_contiguous_and_odd_dtype_inputs_draw_like_canonical_ones(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    history = approach_history(ee_open)
    canonical = draw_cues(
        rgb, depth, camera, ee_open, kind="fixed", style="default+trajectory", inputs=CueInputs(history=history)
    )
    odd = CueInputs(history=np.asfortranarray(history.astype(">f8")))
    assert np.array_equal(
        draw_cues(rgb, depth, camera, ee_open, kind="fixed", style="default+trajectory", inputs=odd), canonical
    )
    strided = np.repeat(rgb, 2, axis=1)[:, ::2]
    assert np.array_equal(
        draw_cues(
            strided, depth.astype(np.float64), camera, ee_open, kind="fixed", style="default+trajectory", inputs=odd
        ),
        canonical,
    )
    image = np.asfortranarray(rgb)
    draw_cues_inplace(image, depth, camera, ee_open, kind="fixed", style="default+trajectory", inputs=odd)
    assert np.array_equal(image, canonical)


# -- fuzz ---------------------------------------------------------------------------------------------------

BAD_ARRAYS = [None, "text", [1, "a"], np.full((2, 3), np.inf), np.zeros((2, 2)), np.zeros((2, 3, 3)), 1.5, True,
              np.zeros((0, 3)), np.eye(4), np.zeros((3, 7), ">f4"), [[1, 2], [3]]]  # fmt: skip
CUE_NAMES = st.sampled_from([*CUE_PRESETS, "default+chunk_absolute+trajectory_dots", "nope+axes", 7, None])


@given(
    seed=st.integers(0, 2**32 - 1),
    cues=CUE_NAMES,
    kind=st.sampled_from(["fixed", "wrist"]),
    history=st.sampled_from(["good"] * 4 + list(range(len(BAD_ARRAYS)))),
    chunk=st.sampled_from(["good"] * 4 + list(range(len(BAD_ARRAYS)))),
    base=st.sampled_from(["none", "good", "bad"]),
    inplace=st.booleans(),
    occlusion_off=st.booleans(),
)
@settings(FUZZ, max_examples=400)
def test_draw_cues_returns_or_raises_a_named_input_error(
    seed, cues, kind, history, chunk, base, inplace, occlusion_off
):
    rng = np.random.default_rng(seed)
    height, width = int(rng.integers(4, 24)), int(rng.integers(4, 24))
    rgb = rng.integers(0, 256, size=(height, width, 3), dtype=np.uint8)
    depth, scale = make_depth(rng, height, width, None, "float32")
    camera = Camera(*camera_arrays(rng, width, height), width, height)
    ee = EndEffector(
        rng.normal(scale=0.2, size=3), rng.normal(size=4), bool(rng.integers(2)), "xyzw", gripper_width_m=0.01
    )
    arrays = {
        "history": rng.normal(scale=0.3, size=(int(rng.integers(0, 40)), 3))
        if history == "good"
        else BAD_ARRAYS[history],
        "chunk": rng.normal(scale=0.3, size=(int(rng.integers(0, 20)), 7)) if chunk == "good" else BAD_ARRAYS[chunk],
    }
    if base != "none":
        arrays["world_from_base"] = rigid_transform(aimbot.quat_to_matrix(rng.normal(size=4)), rng.normal(size=3))
        if base == "bad":
            arrays["world_from_base"] = arrays["world_from_base"][:3]
    inputs = call_checked(CueInputs, **arrays)
    if isinstance(inputs, InputError):
        return
    if occlusion_off and isinstance(cues, str) and not isinstance(stack := call_checked(cue_preset, cues), InputError):
        cues = CueStack(stack.name, stack.style, tuple(replace(cue, occlusion=None) for cue in stack.extras))
    if inplace:
        image = rgb.copy()
        call_checked(
            draw_cues_inplace, image, depth, camera, ee, kind=kind, style=cues, inputs=inputs, drawn_into=image
        )
    else:
        result = call_checked(draw_cues, rgb, depth, camera, ee, kind=kind, style=cues, inputs=inputs)
        if isinstance(result, InputError):
            assert NAMED.match(str(result))
        else:
            assert result.shape == rgb.shape and result.dtype == np.uint8


# -- the command line ---------------------------------------------------------------------------------------


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "aimbot.cli", *args], capture_output=True, text=True, timeout=300)


def test_styles_lists_every_preset_and_cue_with_a_description():
    result = run_cli("styles")
    assert result.returncode == 0
    lines = result.stdout.splitlines()
    for name in [*PRESETS, *EXTRA_CUES, *COMBINED_PRESETS]:
        (line,) = [line for line in lines if line.split()[:1] == [name]]
        assert len(line.split()) >= 3, line  # name, then a description
    names = run_cli("styles", "--names").stdout.split()
    assert names == [*PRESETS, *EXTRA_CUES, *COMBINED_PRESETS]


def test_render_draws_a_combined_preset_from_files(tmp_path, fixed_view, ee_open):
    from PIL import Image

    rgb, depth, camera = fixed_view
    Image.fromarray(rgb).save(tmp_path / "rgb.png")
    np.save(tmp_path / "depth.npy", depth)
    camera_json = {"K": camera.K.tolist(), "width": camera.width, "height": camera.height}
    (tmp_path / "camera.json").write_text(json.dumps({**camera_json, "cam_from_world": camera.cam_from_world.tolist()}))
    (tmp_path / "ee.json").write_text(
        json.dumps(
            {
                "position": ee_open.position.tolist(),
                "quat": ee_open.quat.tolist(),
                "quat_order": "xyzw",
                "is_open": True,
            }
        )
    )
    history = approach_history(ee_open)
    (tmp_path / "history.json").write_text(json.dumps(history.tolist()))
    np.save(tmp_path / "chunk.npy", approach_chunk())
    files = ["render", "--rgb", str(tmp_path / "rgb.png"), "--depth", str(tmp_path / "depth.npy")]
    files += ["--camera", str(tmp_path / "camera.json"), "--ee", str(tmp_path / "ee.json")]
    base = rigid_transform(euler_to_matrix([0.0, 0.0, 30.0], degrees=True), [0.1, 0.0, 0.0])
    (tmp_path / "base.json").write_text(json.dumps(base.tolist()))
    result = run_cli(*files, "--style", "default+trajectory+chunk+axes", "--history", str(tmp_path / "history.json"),
                     "--chunk", str(tmp_path / "chunk.npy"), "--world-from-base", str(tmp_path / "base.json"),
                     "--out", str(tmp_path / "out.png"))  # fmt: skip
    assert result.returncode == 0, result.stderr
    inputs = CueInputs(history=history, chunk=approach_chunk(), world_from_base=base)
    expected = draw_cues(
        rgb, depth, camera, ee_open, kind="fixed", style="default+trajectory+chunk+axes", inputs=inputs
    )
    without_base = CueInputs(history=history, chunk=approach_chunk())
    stack = "default+trajectory+chunk+axes"
    assert not np.array_equal(expected, draw_cues(rgb, depth, camera, ee_open, style=stack, inputs=without_base))
    assert np.array_equal(np.asarray(Image.open(tmp_path / "out.png").convert("RGB")), expected)
    (tmp_path / "bad.json").write_text(json.dumps([[1, 2], [3, 4]]))
    result = run_cli(
        *files, "--style", "trajectory", "--history", str(tmp_path / "bad.json"), "--out", str(tmp_path / "x.png")
    )
    assert result.returncode == 2
    assert result.stderr.strip() == (
        "aimbot render: error: history: has shape (2, 2); pass past positions of shape (T, 3)"
    )
    result = run_cli(*files, "--style", "trajectory", "--out", str(tmp_path / "x.png"))
    assert result.returncode == 2 and "inputs.history: is None but the cues draw a trajectory" in result.stderr
    assert not (tmp_path / "x.png").exists()
