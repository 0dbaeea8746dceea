"""One signature shape for every public function (docs/conventions.md, "One signature shape"): the data
positionally, every option keyword-only, the style named ``style``; the old forms warn and draw the same."""

from __future__ import annotations

import inspect

import numpy as np
import pytest

import aimbot
import aimbot.sim
from aimbot import CueInputs, View
from aimbot.synthetic import approach_history, gripper_pose

#: Each public function of the shape and its positional (data) parameters; everything else is keyword-only.
DATA_PARAMETERS = {
    aimbot.shooting_line: ("rgb", "depth", "camera", "ee"),
    aimbot.reticle: ("rgb", "depth", "camera", "ee"),
    aimbot.shooting_line_inplace: ("rgb", "depth", "camera", "ee"),
    aimbot.reticle_inplace: ("rgb", "depth", "camera", "ee"),
    aimbot.draw_cues: ("rgb", "depth", "camera", "ee"),
    aimbot.draw_cues_inplace: ("rgb", "depth", "camera", "ee"),
    aimbot.render_batch: ("rgb", "depth", "camera", "ee"),
    aimbot.augment: ("views", "ee"),
    aimbot.trace: ("depth", "camera", "ee"),
    aimbot.trace_batch: ("depth", "camera", "ee"),
    aimbot.metric_depth: ("depth",),
    aimbot.sim.metric_depth: ("depth_buffer",),
    aimbot.ViewDrawer: (),  # options only, bound for a stream
    aimbot.ViewDrawer.draw: ("self", "rgb", "depth", "K", "cam_from_world", "position", "quat", "is_open"),
}


@pytest.mark.parametrize("function", DATA_PARAMETERS, ids=lambda f: f"{f.__module__}.{f.__name__}")
def test_the_data_is_positional_and_every_option_a_keyword(function):
    parameters = inspect.signature(function).parameters.values()
    positional = tuple(p.name for p in parameters if p.kind is p.POSITIONAL_OR_KEYWORD)
    assert positional == DATA_PARAMETERS[function]
    options = [p for p in parameters if p.name not in positional]
    assert all(p.kind in (p.KEYWORD_ONLY, p.VAR_KEYWORD) for p in options)
    assert "cues" not in {p.name for p in options}, "the style is named style everywhere"
    if "kind" in {p.name for p in options}:
        assert inspect.signature(function).parameters["kind"].default == "fixed"


def test_the_old_positional_forms_warn_and_draw_the_same_pixels(fixed_view, wrist_view, ee_open):
    rgb, depth, camera = fixed_view
    wrist_rgb, wrist_depth, wrist_camera = wrist_view
    for function, view in (
        (aimbot.shooting_line, fixed_view),
        (aimbot.reticle, wrist_view),
    ):
        with pytest.warns(DeprecationWarning, match=r"pass style= by keyword"):
            old = function(*view, ee_open, "bullseye")
        assert np.array_equal(old, function(*view, ee_open, style="bullseye"))
    for function, view in ((aimbot.shooting_line_inplace, fixed_view), (aimbot.reticle_inplace, wrist_view)):
        old_image, new_image = view[0].copy(), view[0].copy()
        with pytest.warns(DeprecationWarning, match=r"pass style= by keyword"):
            old_trace = function(old_image, *view[1:], ee_open, "small_scale")
        new_trace = function(new_image, *view[1:], ee_open, style="small_scale")
        assert np.array_equal(old_image, new_image) and old_trace.last_visible == new_trace.last_visible
    inputs = CueInputs(history=approach_history(ee_open))
    with pytest.warns(DeprecationWarning, match=r"pass kind=, style=, inputs= by keyword"):
        old = aimbot.draw_cues(wrist_rgb, wrist_depth, wrist_camera, ee_open, "wrist", "default+trajectory", inputs)
    new = aimbot.draw_cues(
        wrist_rgb, wrist_depth, wrist_camera, ee_open, kind="wrist", style="default+trajectory", inputs=inputs
    )
    assert np.array_equal(old, new) and not np.array_equal(new, wrist_rgb)
    with pytest.warns(DeprecationWarning, match=r"pass style= instead of cues="):
        renamed = aimbot.draw_cues(
            wrist_rgb, wrist_depth, wrist_camera, ee_open, kind="wrist", cues="default+trajectory", inputs=inputs
        )
    assert np.array_equal(renamed, new)
    image = rgb.copy()
    with pytest.warns(DeprecationWarning, match=r"pass kind=, style= by keyword"):
        aimbot.draw_cues_inplace(image, depth, camera, ee_open, "fixed", "bullseye")
    assert np.array_equal(image, aimbot.draw_cues(rgb, depth, camera, ee_open, style="bullseye"))
    batch_ee = aimbot.EndEffector(ee_open.position[None], ee_open.quat[None], np.array([True]), ee_open.quat_order)
    with pytest.warns(DeprecationWarning, match=r"pass kind=, style= by keyword"):
        old = aimbot.render_batch(wrist_rgb[None], wrist_depth[None], wrist_camera, batch_ee, "wrist", "bullseye")
    new = aimbot.render_batch(
        wrist_rgb[None], wrist_depth[None], wrist_camera, batch_ee, kind="wrist", style="bullseye"
    )
    assert np.array_equal(old, new) and np.array_equal(new[0], aimbot.reticle(*wrist_view, ee_open, style="bullseye"))
    views = {"front": View(*fixed_view, "fixed"), "wrist": View(*wrist_view, "wrist")}
    with pytest.warns(DeprecationWarning, match=r"pass style= by keyword"):
        old_frame = aimbot.augment(views, ee_open, "bullseye")
    new_frame = aimbot.augment(views, ee_open, style="bullseye")
    for name in views:
        assert np.array_equal(old_frame.images[name], new_frame.images[name])
    millimetres = (depth * 1000).astype(np.uint16)
    with pytest.warns(DeprecationWarning, match=r"pass depth_scale= by keyword"):
        old_depth = aimbot.metric_depth(millimetres, 0.001)
    np.testing.assert_array_equal(old_depth, aimbot.metric_depth(millimetres, depth_scale=0.001))


def test_the_new_form_draws_stacks_on_every_view_and_rejects_what_no_form_took(fixed_view, wrist_view, ee_open):
    views = {"front": View(*fixed_view, "fixed"), "wrist": View(*wrist_view, "wrist")}
    inputs = CueInputs(history=approach_history(ee_open))
    frame = aimbot.augment(views, ee_open, style="default+trajectory", inputs=inputs)
    for name, view in views.items():
        alone = aimbot.draw_cues(
            view.rgb, view.depth, view.camera, ee_open, kind=view.kind, style="default+trajectory", inputs=inputs
        )
        assert np.array_equal(frame.images[name], alone)
    rgb, depth, camera = fixed_view
    with pytest.raises(TypeError, match="takes at most 5 positional arguments"):
        aimbot.shooting_line(rgb, depth, camera, ee_open, "default", None)
    with pytest.raises(TypeError, match="multiple values for argument 'style'"):
        aimbot.shooting_line(rgb, depth, camera, ee_open, "default", style="default")
    with pytest.raises(TypeError, match="got both cues= and style="):
        aimbot.draw_cues(rgb, depth, camera, ee_open, cues="default", style="default")
    with pytest.raises(TypeError):
        aimbot.trace(depth, camera, ee_open, "wrist")  # keyword-only there from the start: no old form to keep


def test_an_old_form_warns_at_the_line_that_calls_it(fixed_view):
    rgb, depth, camera = fixed_view
    with pytest.warns(DeprecationWarning) as caught:
        aimbot.shooting_line(rgb, depth, camera, gripper_pose(), "default")
    assert caught[0].filename == __file__
