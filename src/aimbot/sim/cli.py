"""``aimbot demo``: command-line entry of :mod:`aimbot.sim.demo` (standard library only at import time)."""

from __future__ import annotations

import argparse
import sys
from typing import Any

# Kept in sync with aimbot.sim.demo.DEFAULT_STEPS (checked by tests/sim/test_cli.py); duplicated here so
# that building the parser imports nothing heavy.
DEFAULT_STEPS = 100
# The demo's runtime at the defaults (256x256, 100 steps), stated once: --help, README.md and docs/sim.md quote
# it (tests/test_cli.py checks). Measured: 29 s on 2 idle cores; 116 s with ~10 other busy processes on them.
DEFAULT_RUNTIME = "about 30 s on 2 idle cores with OSMesa software rendering, about 2 min on 2 busy ones"
GL_ERROR_WORDS = ("opengl", "egl", "osmesa", "glfw", "mujoco_gl", "display", "gl context", "pyopengl")


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register ``demo`` on the ``aimbot`` command's subparsers."""
    # imported here: building the parser imports nothing heavy (importing aimbot.cli_common loads aimbot)
    from aimbot.cli_common import STYLE_HELP, add_hidden_alias, add_quiet_argument, add_size_argument

    demo = subparsers.add_parser(
        "demo",
        help="scripted robosuite grasp with AimBot cues: writes an mp4 and a contact sheet",
        description=(
            "Run a robosuite scene (Panda; default Lift), drive a scripted approach-grasp-lift, draw "
            "AimBot's shooting line on the fixed camera and the reticle on the wrist camera every step, "
            f"and write an mp4 plus a raw-vs-augmented contact sheet. The default {DEFAULT_STEPS} steps "
            f"at 256x256 take {DEFAULT_RUNTIME} (a first run also compiles the kernels once)."
        ),
    )
    demo.add_argument("--env", default="Lift", help="robosuite environment (Lift, Stack, PickPlaceCan, ...)")
    demo.add_argument("--task", type=demo_task, default=None, metavar="SUITE:TASK_ID",
                      help="a LIBERO task instead of --env, e.g. libero_spatial:0 (default: none; needs LIBERO: "
                      "pip install 'aimbot[libero]')")  # fmt: skip
    add_hidden_alias(demo, "--scene", "task", type=libero_demo_task)
    demo.add_argument("--style", default="default", help=STYLE_HELP)
    add_size_argument(demo, "256", "render size of both cameras")
    add_hidden_alias(demo, "--width", "width", type=int, default=None)
    add_hidden_alias(demo, "--height", "height", type=int, default=None)
    demo.add_argument("--steps", type=int, default=DEFAULT_STEPS, help="control steps")
    demo.add_argument("--out", default="aimbot_demo", help="output folder")
    demo.add_argument("--seed", type=int, default=0, help="scene seed")
    add_quiet_argument(demo, old=True)
    demo.add_argument("--view", action="store_true", help="also log the run to a rerun recording "
                      "<out>/<stem>.rrd (images, depth, frustums, EE path; pip install aimbot[view])")  # fmt: skip
    demo.set_defaults(func=run_demo_command)


def demo_task(text: str) -> tuple[str, str]:
    """``aimbot demo --task``: ``("libero", "SUITE:TASK_ID")``; a name without ``:`` is the old spelling of
    ``--env`` (``--task Lift``), ``("env", name)``."""
    if ":" not in text and not text.lower().startswith("libero"):
        return "env", text
    return libero_demo_task(text)


def libero_demo_task(text: str) -> tuple[str, str]:
    """``("libero", "SUITE:TASK_ID")`` of a LIBERO task ``text`` (``aimbot demo --task``, old ``--scene``)."""
    from aimbot.cli_common import parse_libero_task

    suite, task_id = parse_libero_task(text)
    return "libero", f"{suite}:{task_id}"


def run_demo_command(args: argparse.Namespace) -> int:
    """Handler of ``aimbot demo``; returns the exit code (0 ok, 2 bad input, 3 no offscreen OpenGL)."""
    from aimbot.sim.gl import GLUnavailableError, configure_headless_gl, explain_render_failure

    try:
        configure_headless_gl()
    except GLUnavailableError as error:
        print(f"aimbot demo: error: {error}", file=sys.stderr)
        return 3
    from aimbot.cli_common import report_error
    from aimbot.errors import InputError
    from aimbot.sim.demo import DemoConfig, run_demo

    kind, name = args.task if args.task is not None else ("env", args.env)
    width, height = args.size
    config = DemoConfig(task=name if kind == "env" else args.env, scene=name if kind == "libero" else None,
                        style=args.style, width=width if args.width is None else args.width,
                        height=height if args.height is None else args.height, steps=args.steps, out=args.out,
                        seed=args.seed, view=args.view)  # fmt: skip
    try:
        result = run_demo(config, progress=not args.quiet)
    except InputError as error:
        return report_error("demo", error)
    except (ImportError, RuntimeError, OSError, AttributeError) as error:
        if not any(word in str(error).lower() for word in GL_ERROR_WORDS):
            raise
        print(f"aimbot demo: error: {explain_render_failure(error)}", file=sys.stderr)
        return 3
    print(f"aimbot demo: {result.steps} steps in {result.seconds:.0f} s ({config.scene or config.task}: "
          f"{demo_outcome(result)}); "
          f"wrote {result.video} and {result.sheet}")  # fmt: skip
    if result.recording is not None:
        print(f"wrote {result.recording} (open it with: rerun {result.recording})")
    return 0


def demo_outcome(result: Any) -> str:
    """The demo's last words on the task: solved, cut short before the script's lift, or not this task's goal."""
    if result.success:
        return "success"
    if result.final_phase != "lift":
        return (f"not solved in {result.steps} steps: the script was still in its {result.final_phase} phase "
                f"(it lifts by step ~60; the default is {DEFAULT_STEPS} steps)")  # fmt: skip
    return "not solved: the script grasps and lifts, and this task's success check asks for more (Lift's does not)"
