"""``aimbot demo``: command-line entry of :mod:`aimbot.sim.demo` (standard library only at import time)."""

from __future__ import annotations

import argparse
import sys

# Kept in sync with aimbot.sim.demo.DEFAULT_STEPS (checked by tests/sim/test_cli.py); duplicated here so
# that building the parser imports nothing heavy.
DEFAULT_STEPS = 100
# The demo's runtime at the defaults (256x256, 100 steps), stated once: --help, README.md and docs/sim.md quote
# it (tests/test_cli.py checks). Measured: 29 s on 2 idle cores; 116 s with ~10 other busy processes on them.
DEFAULT_RUNTIME = "about 30 s on 2 idle cores with OSMesa software rendering, about 2 min on 2 busy ones"
GL_ERROR_WORDS = ("opengl", "egl", "osmesa", "glfw", "mujoco_gl", "display", "gl context", "pyopengl")


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register ``demo`` on the ``aimbot`` command's subparsers."""
    from aimbot.cli import STYLE_HELP  # the one list of style names (aimbot.cli imports the standard library only)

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
    demo.add_argument("--task", default="Lift", help="robosuite environment (Lift, Stack, PickPlaceCan, ...)")
    demo.add_argument("--scene", default=None, help="a LIBERO scene instead, SUITE:TASK_ID (e.g. libero_spatial:0; "
                      "needs LIBERO: pip install 'aimbot[libero]')")  # fmt: skip
    demo.add_argument("--style", default="default", help=STYLE_HELP)
    demo.add_argument("--width", type=int, default=256, help="render width in pixels (default 256)")
    demo.add_argument("--height", type=int, default=256, help="render height in pixels (default 256)")
    demo.add_argument("--steps", type=int, default=DEFAULT_STEPS, help=f"control steps (default {DEFAULT_STEPS})")
    demo.add_argument("--out", default="aimbot_demo", help="output folder (default ./aimbot_demo)")
    demo.add_argument("--seed", type=int, default=0, help="scene seed")
    demo.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    demo.add_argument("--view", action="store_true", help="also log the run to a rerun recording "
                      "<out>/<stem>.rrd (images, depth, frustums, EE path; pip install aimbot[view])")  # fmt: skip
    demo.set_defaults(func=run_demo_command)


def run_demo_command(args: argparse.Namespace) -> int:
    """Handler of ``aimbot demo``; returns the exit code (0 ok, 2 bad input, 3 no offscreen OpenGL)."""
    from aimbot.sim.gl import GLUnavailableError, configure_headless_gl, explain_render_failure

    try:
        configure_headless_gl()
    except GLUnavailableError as error:
        print(f"aimbot demo: error: {error}", file=sys.stderr)
        return 3
    from aimbot.cli import report_error
    from aimbot.errors import InputError
    from aimbot.sim.demo import DemoConfig, run_demo

    config = DemoConfig(task=args.task, scene=args.scene, style=args.style, width=args.width, height=args.height,
                        steps=args.steps, out=args.out, seed=args.seed, view=args.view)  # fmt: skip
    try:
        result = run_demo(config, progress=not args.no_progress)
    except InputError as error:
        return report_error("demo", error)
    except (ImportError, RuntimeError, OSError, AttributeError) as error:
        if not any(word in str(error).lower() for word in GL_ERROR_WORDS):
            raise
        print(f"aimbot demo: error: {explain_render_failure(error)}", file=sys.stderr)
        return 3
    outcome = "success" if result.success else "not solved: the script only grasps and lifts"
    print(f"aimbot demo: {result.steps} steps in {result.seconds:.0f} s ({args.scene or args.task}: {outcome}); "
          f"wrote {result.video} and {result.sheet}")  # fmt: skip
    if result.recording is not None:
        print(f"wrote {result.recording} (open it with: rerun {result.recording})")
    return 0
