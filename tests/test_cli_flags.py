"""One flag name per idea across the ``aimbot`` subcommands, old spellings kept as hidden aliases, every default shown
in ``--help``, and the texts the commands print (issue 22 items 1 and 4)."""

from __future__ import annotations

import argparse
import re

import pytest

from aimbot.cli import STYLE_DESCRIPTIONS, build_parser, main
from aimbot.cli_common import DefaultsHelpFormatter


def subcommands() -> dict[str, argparse.ArgumentParser]:
    """Every subcommand's parser by name."""
    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def documented_options(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """The options ``--help`` lists (not ``-h``, not hidden aliases)."""
    return [
        a
        for a in parser._actions
        if a.option_strings and a.help != argparse.SUPPRESS and not isinstance(a, argparse._HelpAction)
    ]


def required_choices(parser: argparse.ArgumentParser) -> list[argparse.Action]:
    """The options of ``parser``'s required mutually exclusive groups (one of them must be given)."""
    return [a for group in parser._mutually_exclusive_groups if group.required for a in group._group_actions]


def expanded_help(action: argparse.Action) -> str:
    return " ".join(DefaultsHelpFormatter("aimbot")._expand_help(action).split())


def test_every_option_that_takes_a_value_shows_its_default():
    """An option left out does something: its help says what (the value, or the meaning of "not given")."""
    missing = []
    for name, parser in subcommands().items():
        for action in documented_options(parser):
            if action.required or action.nargs == 0 or action in required_choices(parser):
                continue  # required options, on/off flags and one-of-a-required-group have no default to show
            text = expanded_help(action)
            shown = "(default" in text and (action.default is None or str(action.default) in text)
            if not shown:
                missing.append(f"aimbot {name} {action.option_strings[0]}: {text!r}")
    assert not missing, "\n".join(missing)


@pytest.mark.parametrize(
    ("command", "flag", "default"),
    [("render", "--kind", "fixed"), ("augment", "--style", "default"), ("regenerate", "--size", "256"),
     ("demo", "--env", "Lift")],
)  # fmt: skip
def test_help_names_the_default(command, flag, default, capsys):
    with pytest.raises(SystemExit):
        main([command, "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert re.search(re.escape(flag) + r" [^-]*\(default: " + re.escape(default) + r"\)", text), text


def option_names(parser: argparse.ArgumentParser) -> set[str]:
    return {string for action in documented_options(parser) for string in action.option_strings}


def test_one_name_per_idea():
    """Image size is --size, hiding progress --quiet, everywhere; the old names are not documented anywhere."""
    commands = subcommands()
    for name, parser in commands.items():
        names = option_names(parser)
        assert not names & {"--width", "--height", "--resolution", "--no-progress", "--scene"}, name
    for name in ("demo", "regenerate", "libero-eval", "libero-record", "example"):
        assert "--size" in option_names(commands[name]), name
    for name in ("demo", "regenerate", "augment", "libero-eval", "libero-record"):
        assert "--quiet" in option_names(commands[name]), name
    # --task is a LIBERO task wherever it is documented; the robosuite env and the instruction have their own names
    for name, parser in commands.items():
        for action in documented_options(parser):
            if "--task" in action.option_strings:
                assert action.metavar == "SUITE:TASK_ID", name
    assert "--env" in option_names(commands["demo"]) and "--instruction" in option_names(commands["augment"])


def parsed(*argv: str) -> argparse.Namespace:
    return build_parser().parse_args(list(argv))


@pytest.mark.parametrize(
    ("old", "new", "attribute"),
    [
        (["demo", "--task", "Stack"], ["demo", "--env", "Stack"], None),
        (["demo", "--scene", "libero_spatial:3"], ["demo", "--task", "libero_spatial:3"], "task"),
        (["demo", "--no-progress"], ["demo", "--quiet"], "quiet"),
        (["libero-eval", "--resolution", "128"], ["libero-eval", "--size", "128"], "size"),
        (["libero-eval", "--no-progress"], ["libero-eval", "--quiet"], "quiet"),
        (["libero-record", "--task", "libero_object:0", "--resolution", "64"],
         ["libero-record", "--task", "libero_object:0", "--size", "64"], "size"),
        (["libero-record", "--task", "libero_object:0", "--no-progress"],
         ["libero-record", "--task", "libero_object:0", "--quiet"], "quiet"),
        (["augment", "s", "d", "--spec", "x.toml", "--task", "lift it"],
         ["augment", "s", "d", "--spec", "x.toml", "--instruction", "lift it"], "instruction"),
    ],
)  # fmt: skip
def test_an_old_spelling_still_works(old, new, attribute):
    then, now = parsed(*old), parsed(*new)
    if attribute is not None:
        assert getattr(then, attribute) == getattr(now, attribute)
        alias = next(flag for flag in old if flag.startswith("--") and flag not in new)
        assert alias not in option_names(subcommands()[old[0]])  # accepted, not documented
    else:  # demo --task NAME without SUITE: is the old --env NAME; --task documents the LIBERO task
        assert then.task == ("env", "Stack") and now.env == "Stack" and now.task is None


def test_demo_width_and_height_still_set_the_size(monkeypatch, capsys):
    """``aimbot demo --width W --height H`` (the old spelling) renders W x H, as ``--size WxH`` does."""
    import aimbot.sim.demo as demo
    import aimbot.sim.gl as gl

    seen = []

    def fake_run(config, progress):
        seen.append((config.width, config.height, config.task, config.scene, progress))
        raise demo.fail("--steps", "is fake", "stop here")

    monkeypatch.setattr(gl, "configure_headless_gl", lambda: None)
    monkeypatch.setattr(demo, "run_demo", fake_run)
    assert main(["demo", "--width", "96", "--height", "64", "--task", "Stack", "--no-progress"]) == 2
    assert main(["demo", "--size", "96x64", "--env", "Stack", "--quiet"]) == 2
    assert main(["demo", "--scene", "libero_spatial:2"]) == 2
    assert seen == [(96, 64, "Stack", None, False), (96, 64, "Stack", None, False),
                    (256, 256, "Lift", "libero_spatial:2", True)]  # fmt: skip
    capsys.readouterr()


@pytest.mark.parametrize("size", ["0", "0x0", "-3", "12x", "axb", "1x2x3"])
def test_a_bad_size_is_one_error_line_without_a_nonsense_example(size, capsys):
    with pytest.raises(SystemExit) as stopped:
        main(["regenerate", "a.hdf5", "b.hdf5", "--size", size])
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1, lines
    error = lines[0]
    assert stopped.value.code == 2 and error.startswith(f"aimbot regenerate: error: --size: '{size}' is not an")
    assert "0x0" not in error.replace(f"'{size}'", "") and "e.g. 256" in error


def test_an_odd_regenerate_size_suggests_a_real_size():
    from aimbot.datasets.regenerate import RegenerateConfig
    from aimbot.errors import InputError

    with pytest.raises(InputError, match=r"e\.g\. 2x2"):
        RegenerateConfig(("agentview",), 0, 0)
    with pytest.raises(InputError, match=r"e\.g\. 82x2"):
        RegenerateConfig(("agentview",), 81, 1)


def test_quiet_help_says_what_it_hides():
    commands = subcommands()
    for name in ("augment", "regenerate", "demo", "libero-eval", "libero-record"):
        quiet = next(a for a in commands[name]._actions if "--quiet" in a.option_strings)
        assert "progress" in quiet.help, name
        assert ("simulator" in quiet.help) == (name == "regenerate"), name
        assert "regenerate" not in quiet.help, name


def test_stale_texts_are_gone(capsys):
    assert "as far as Style expresses it" not in STYLE_DESCRIPTIONS["aimbot_libero"]
    assert main(["styles"]) == 0
    assert "as far as Style expresses it" not in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["libero-eval", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "<task>.json" not in text and "<id>_<task name>.json" in text


def test_libero_eval_help_names_the_files_it_writes():
    """The help's example file name is what :func:`aimbot.sim.libero.evaluate` writes for a task."""
    pytest.importorskip("gymnasium", reason="aimbot.sim.libero needs gymnasium (extra sim)")
    from aimbot.sim.libero import task_file_stem

    help_text = " ".join(subcommands()["libero-eval"].description.split())
    stem = task_file_stem(0, "pick up the alphabet soup and place it in the basket")
    assert stem == "00_pick_up_the_alphabet_soup_and_place_it_in_the_basket"
    assert "00_pick_up_the_..._basket.json" in help_text and stem.startswith("00_pick_up_the_")


def test_a_short_demo_says_why_it_did_not_solve_lift():
    from aimbot.sim.cli import demo_outcome
    from aimbot.sim.demo import DemoResult

    short = DemoResult("v.mp4", "s.png", 20, False, 1.0, None, "descend")
    text = demo_outcome(short)
    assert "only grasps and lifts" not in text and "descend" in text and "20 steps" in text
    lifted = DemoResult("v.mp4", "s.png", 100, False, 1.0, None, "lift")
    assert "success check" in demo_outcome(lifted)
    assert demo_outcome(DemoResult("v.mp4", "s.png", 100, True, 1.0)) == "success"


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (["augment", "in", "out", "--layuot", "lerobot"],
         "aimbot augment: error: --layuot: is not an option of aimbot augment; did you mean --layout?"),
        (["styles", "--verbsoe=1"], "aimbot styles: error: --verbsoe: is not an option of aimbot styles; did you mean "
         "--verbose?"),
        (["styles", "extra"], "aimbot styles: error: extra: extra argument(s) of aimbot styles; see aimbot styles "
         "--help"),
    ],
)  # fmt: skip
def test_an_unknown_option_is_refused_by_its_command_with_the_nearest_option(argv, expected, capsys):
    with pytest.raises(SystemExit) as stopped:
        main(argv)
    assert stopped.value.code == 2
    assert capsys.readouterr().err == expected + "\n"


def test_a_hidden_alias_is_not_offered_for_a_typo(capsys):
    with pytest.raises(SystemExit):
        main(["augment", "in", "out", "--no-progres"])
    error = capsys.readouterr().err
    assert error.startswith("aimbot augment: error: --no-progres: is not an option") and "--no-progress" not in error
