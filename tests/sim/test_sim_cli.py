"""The ``demo`` subcommand: registration, defaults, headless-GL selection and its error messages."""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

import pytest

from aimbot.sim import cli
from aimbot.sim.gl import INSTALL_HINT, GLUnavailableError, configure_headless_gl

SRC = Path(__file__).resolve().parents[2] / "src"

# Holds on robosuite 1.4 (LIBERO's, in .venv-libero) and 1.5: runs in both environments.
pytestmark = pytest.mark.sim_both


def parser() -> argparse.ArgumentParser:
    root = argparse.ArgumentParser(prog="aimbot")
    cli.add_commands(root.add_subparsers(dest="command"))
    return root


def test_demo_is_registered_with_defaults() -> None:
    from aimbot.sim.demo import DEFAULT_STEPS, DemoConfig

    args = parser().parse_args(["demo"])
    assert args.func is cli.run_demo_command
    defaults = (args.env, args.task, args.style, args.size, args.out)
    assert defaults == ("Lift", None, "default", (256, 256), "aimbot_demo")
    assert args.steps == cli.DEFAULT_STEPS == DEFAULT_STEPS == DemoConfig().steps
    args = parser().parse_args(["demo", "--env", "Stack", "--style", "bullseye", "--size", "128x96", "--steps", "5"])
    assert (args.env, args.style, args.size, args.steps) == ("Stack", "bullseye", (128, 96), 5)


def test_cli_module_imports_only_the_standard_library() -> None:
    code = (
        "import sys, importlib.util; spec = importlib.util.spec_from_file_location('c', sys.argv[1]);"
        "m = importlib.util.module_from_spec(spec); spec.loader.exec_module(m);"
        "bad = [n for n in ('numpy', 'aimbot', 'mujoco', 'robosuite') if n in sys.modules]; print(bad)"
    )
    out = subprocess.run([sys.executable, "-c", code, cli.__file__], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_headless_gl_choice() -> None:
    found = {"OSMesa": "libOSMesa.so.8", "EGL": "libEGL.so.1"}
    env: dict[str, str] = {}
    assert configure_headless_gl(env, found.get, "linux") == "osmesa"
    assert env == {"MUJOCO_GL": "osmesa", "PYOPENGL_PLATFORM": "osmesa"}
    env = {}
    assert configure_headless_gl(env, {"EGL": "libEGL.so.1"}.get, "linux") == "egl"
    env = {"MUJOCO_GL": "egl"}
    assert configure_headless_gl(env, found.get, "linux") == "egl"  # an explicit choice is kept
    env = {"DISPLAY": ":0"}
    assert configure_headless_gl(env, found.get, "linux") is None and "MUJOCO_GL" not in env
    with pytest.raises(GLUnavailableError, match="apt-get install libosmesa6.*apt-get install libegl1"):
        configure_headless_gl({}, lambda name: None, "linux")


def test_demo_without_gl_prints_what_to_install(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    import aimbot.sim.gl as gl

    def no_gl(*args: object, **kwargs: object) -> None:
        raise GLUnavailableError(INSTALL_HINT)

    monkeypatch.setattr(gl, "configure_headless_gl", no_gl)
    assert cli.run_demo_command(parser().parse_args(["demo"])) == 3
    assert "apt-get install libosmesa6" in capsys.readouterr().err


def test_demo_bad_task_is_an_input_error(capsys, tmp_path) -> None:
    pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")
    args = parser().parse_args(["demo", "--task", "NoSuchTask", "--out", str(tmp_path), "--no-progress"])
    assert cli.run_demo_command(args) == 2
    assert "task: is 'NoSuchTask'" in capsys.readouterr().err


def test_demo_out_is_checked_before_any_work(tmp_path) -> None:
    """A bad --out is the one line on stderr: checked before robosuite is imported (its import prints warnings)."""
    pytest.importorskip("robosuite", reason="robosuite (aimbot[sim]) is not installed")
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    run = subprocess.run(
        [sys.executable, "-m", "aimbot.cli", "demo", "--out", str(blocker / "demo"), "--no-progress"],
        capture_output=True, text=True, timeout=300, env={**os.environ, "PYTHONPATH": str(SRC)},
    )  # fmt: skip
    assert run.returncode == 2, run.stderr
    lines = run.stderr.splitlines()
    assert len(lines) == 1, run.stderr
    assert lines[0].startswith("aimbot demo: error: --out: ") and "which is a file, not a folder" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file"]


def test_libero_eval_refuses_an_unknown_style_before_starting_the_simulator(capsys) -> None:
    from aimbot.cli import main

    assert main(["libero-eval", "--task", "libero_spatial:0", "--style", "officiallibero"]) == 2
    assert "style: is 'officiallibero': it names 'officiallibero', neither a style preset nor an extra cue" in (
        capsys.readouterr().err
    )
    assert main(["libero-eval", "--task", "libero_spatial:0", "--style", "default+trajectroy"]) == 2  # a stack
    assert "it names 'trajectroy', neither a style preset nor an extra cue" in capsys.readouterr().err


def test_demo_takes_a_stack_and_refuses_an_unknown_one_before_starting_the_simulator(capsys) -> None:
    from aimbot.cli import main

    args = parser().parse_args(["demo", "--style", "default+trajectory+axes"])
    assert args.style == "default+trajectory+axes"
    with pytest.raises(SystemExit):
        parser().parse_args(["demo", "--help"])
    assert "joined with '+'" in capsys.readouterr().out
    assert main(["demo", "--style", "default+trajectroy"]) == 2
    assert "it names 'trajectroy', neither a style preset nor an extra cue" in capsys.readouterr().err
