"""What a user reads: signatures in help(), the text of styles and traces, ``aimbot styles --verbose``, and the
errors of a mistyped style name."""

import inspect
import pydoc

import pytest

import aimbot
from aimbot import CUE_PRESETS, PRESETS, CueStack, InputError, Style, TraceConfig
from aimbot.cli import main as aimbot_main

STYLED_FUNCTIONS = [
    aimbot.shooting_line,
    aimbot.shooting_line_inplace,
    aimbot.reticle,
    aimbot.reticle_inplace,
    aimbot.render_batch,
    aimbot.augment,
    aimbot.draw_cues,
    aimbot.cue_layer,
    aimbot.cue_layer_batch,
]
EVERY_NAME = [*PRESETS, *CUE_PRESETS]


@pytest.mark.parametrize("function", STYLED_FUNCTIONS, ids=lambda f: f.__name__)
def test_help_shows_a_short_signature_naming_the_default_preset(function):
    signature = str(inspect.signature(function))
    default = inspect.signature(function).parameters["style"].default
    assert repr(default) in ("Style(name='default')", "'default'") and repr(default) in signature
    assert len(signature) < 250, signature
    assert max(map(len, pydoc.render_doc(function, renderer=pydoc.plaintext).splitlines())) < 250


@pytest.mark.parametrize("name", list(PRESETS))
def test_a_style_text_names_only_what_differs_and_rebuilds_the_style(name):
    style = PRESETS[name]
    text = repr(style)
    assert text.startswith(f"Style(name={name!r}")
    namespace = {"Style": Style, "TraceConfig": TraceConfig, **vars(aimbot)}
    assert eval(text, namespace) == style  # noqa: S307 - the repr is Python by contract
    differing = [
        f for f in ("line_open", "reticle_shape", "jitter", "trace") if getattr(style, f) != getattr(Style(), f)
    ]
    assert all(f"{f}=" in text for f in differing)
    assert "reticle_width_px=" not in text or style.reticle_width_px != Style().reticle_width_px
    assert "reference_size_px=" not in text  # no preset changes it


def test_short_texts_of_presets_and_cues():
    assert repr(PRESETS["default"]) == "Style(name='default')"
    assert repr(PRESETS["bullseye"]) == "Style(name='bullseye', reticle_shape='bullseye')"
    assert repr(CUE_PRESETS["default+trajectory"]) == "CueStack(name='default+trajectory', extras=(TrajectoryCue(),))"
    assert repr(PRESETS["aimbot_libero"].trace) == "TraceConfig(step_m=0.01, tolerance=18, depth_epsilon_m=0.0)"


def test_a_trace_shows_every_field(fixed_view, ee_open):
    _, depth, camera = fixed_view
    result = aimbot.trace(depth, camera, ee_open)
    text = repr(result)
    assert result.distance_m is not None and result.stop_uv is not None
    for name in ("start_uv", "start_visible", "stop_uv", "distance_m", "surface_at_origin", "last_visible"):
        assert f"{name}=" in text
    for name in ("origin", "direction", "step_m", "visible", "camera"):
        assert f"{name}=" in text
    assert f"distance_m={result.distance_m:.6g}" in text
    assert f"stop_uv=({result.stop_uv[0]:.6g}, {result.stop_uv[1]:.6g})" in text
    assert f"{int(result.visible.sum())} of {len(result.visible)} marched points" in text


def test_styles_verbose_prints_settings_one_a_line(capsys):
    assert aimbot_main(["styles", "--verbose"]) == 0
    out = capsys.readouterr().out
    lines = out.splitlines()
    assert max(map(len, lines)) < 130
    assert any(line.strip() == "trace.step_m = 0.005" for line in lines)  # the default's settings in full
    bullseye = out.split("  bullseye")[1].split("\n  random")[0]
    assert "reticle_shape = 'bullseye'" in bullseye and "line_open" not in bullseye  # only what differs
    chunk_osc = out.split("  chunk_osc")[1].split("\n  chunk_absolute")[0]
    assert "scale_m = 0.05" in chunk_osc


def _message(call) -> str:
    with pytest.raises(InputError) as raised:
        call()
    return str(raised.value)


def test_a_mistyped_preset_key_says_what_was_meant_and_lists_every_name():
    with pytest.raises(KeyError) as raised:
        PRESETS["defualt"]
    assert isinstance(raised.value, InputError)
    message = str(raised.value)
    assert message.startswith(
        "aimbot.PRESETS['defualt']: is 'defualt', not a core style preset (did you mean 'default'"
    )
    assert all(name in message for name in EVERY_NAME)
    assert "default+trajectory" in message
    stacks = str(pytest.raises(KeyError, lambda: CUE_PRESETS["bulseye+axes"]).value)
    assert "did you mean" in stacks
    assert all(name in stacks for name in EVERY_NAME)


def test_functions_taking_a_style_name_say_what_was_meant(fixed_view, ee_open):
    rgb, depth, camera = fixed_view
    message = _message(lambda: aimbot.shooting_line(rgb, depth, camera, ee_open, style="bulleye"))
    assert message.startswith("style: is 'bulleye', not a core style preset (did you mean 'bullseye'?)")
    assert all(name in message for name in EVERY_NAME)
    stack = _message(lambda: aimbot.reticle(rgb, depth, camera, ee_open, style="default+axes"))
    assert stack.startswith("style: is 'default+axes', a cue stack (drawn by aimbot.draw_cues")
    combined = _message(lambda: CueStack.resolve("default+trajectroy"))
    assert "it names 'trajectroy', neither a style preset nor an extra cue (did you mean 'trajectory'" in combined
    assert all(name in combined for name in EVERY_NAME)
    assert "did you mean" not in _message(lambda: Style.resolve("zzzz"))
