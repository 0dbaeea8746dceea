"""The ``aimbot`` command line: ``aimbot render`` here; simulator, dataset and robot commands from their
packages (``aimbot.sim.cli``, ``aimbot.datasets.cli``, ``aimbot.robot.cli``)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from aimbot.cli_common import STYLE_HELP, AimbotParser, add_size_argument, report_error
from aimbot.errors import InputError

#: One line per core style preset for ``aimbot styles``.
STYLE_DESCRIPTIONS = {
    "default": "the paper's cues: green shooting line (purple when closed), red/blue EE dot, green reticle",
    "plain_color": "ablation: every cue gray, no gripper-state colours",
    "grasp_sense": "the reticle turns yellow while a closed gripper holds an object",
    "fixed_length": "ablation: reticle arms of one length, whatever the surface distance",
    "small_scale": "ablation: every size halved",
    "bullseye": "ablation: concentric circles instead of the crosshair",
    "random": "control: cues drawn from a misaligned pose (3 cm, 15 degrees noise)",
    "calibration_noise": "training-time robustness: each camera's extrinsics jittered (1 cm, 1 degree std)",
    "aimbot_libero": "official AimBot LIBERO colours and sizes (1 px, 20-40 px arms) on the paper's geometry",
    "official_libero": "the official LIBERO rendering, rule by rule (0.4 m, tolerance 18/12; docs/official-libero.md)",
    "official_libero_regen": "official_libero with openvla-mini's regeneration constants (0.7 m arm law, "
    "tolerance 10 / 15)",
}


def _render(args: argparse.Namespace) -> int:
    from aimbot.cues import CueInputs, cue_preset, draw_cues_inplace, load_cue_array
    from aimbot.io import camera_from_dict, end_effector_from_dict, load_depth, load_rgb, output_file, save_png
    from aimbot.kernels import announce_compilation

    output_file(args.out)  # checked before any work; written only once the cue is drawn
    rgb = load_rgb(args.rgb)
    depth, scale = load_depth(args.depth, args.depth_scale)
    camera = camera_from_dict(args.camera)
    ee = end_effector_from_dict(args.ee)
    stack = cue_preset(args.style)
    inputs = CueInputs(
        history=None if args.history is None else load_cue_array(args.history, "history"),
        chunk=None if args.chunk is None else load_cue_array(args.chunk, "chunk"),
        world_from_base=None
        if args.world_from_base is None
        else load_cue_array(args.world_from_base, "world-from-base"),
    )
    if (camera.width, camera.height) != (rgb.shape[1], rgb.shape[0]):
        camera = camera.resized(rgb.shape[1], rgb.shape[0]) if args.resize_camera else camera
    announce_compilation()
    out = rgb.copy()
    trace = draw_cues_inplace(out, depth, camera, ee, kind=args.kind, style=stack, inputs=inputs, depth_scale=scale)
    print(f"wrote {save_png(args.out, out)}")
    reason = None if trace is None else trace.undrawn_reason
    if reason is not None:
        cue = "shooting line" if args.kind == "fixed" else "reticle"
        print(f"aimbot render: warning: no {cue} drawn: {reason}; check --ee and --camera (frame, units, quaternion "
              "order) or pick the camera that sees the gripper", file=sys.stderr)  # fmt: skip
    return 0


def _example(args: argparse.Namespace) -> int:
    import shlex

    from aimbot.synthetic import write_example_frame

    files = write_example_frame(args.folder, *args.size)
    out = files["rgb"].with_name("out.png")
    flags = [("--rgb", files["rgb"]), ("--depth", files["depth"]), ("--camera", files["camera"]), ("--ee", files["ee"]),
             ("--out", out)]  # fmt: skip
    print(f"wrote {', '.join(str(path) for path in files.values())}; draw the shooting line with:")
    print(" ".join(["aimbot render", *(f"{flag} {shlex.quote(str(path))}" for flag, path in flags)]))
    return 0


def _styles(args: argparse.Namespace) -> int:
    from aimbot.cues import COMBINED_PRESETS, CUE_PRESETS, EXTRA_CUES
    from aimbot.describe import settings_lines
    from aimbot.style import PRESETS

    if args.names:
        print("\n".join([*PRESETS, *EXTRA_CUES, *COMBINED_PRESETS]))
        return 0
    width = max(map(len, [*PRESETS, *EXTRA_CUES, *COMBINED_PRESETS])) + 2

    def settings(lines: list[str]) -> None:
        if args.verbose:
            print("\n".join(f"  {'':{width}s}  {line}" for line in lines))

    print("core styles (shooting line on fixed views, reticle on wrist views):")
    for name, style in PRESETS.items():
        print(f"  {name:{width}s}{STYLE_DESCRIPTIONS.get(name, 'a core style preset')}")
        if name == "default":
            settings(["every setting:", *settings_lines(style, every=True)])
        else:
            settings(["settings that differ from default:", *settings_lines(style, PRESETS["default"])[1:]])
    print("extra cues (alone they draw no shooting line or reticle; join to a core style with '+', e.g. default+axes):")
    for name, (cue, description) in EXTRA_CUES.items():
        print(f"  {name:{width}s}{description}")
        settings([f"{type(cue).__name__}, every setting:", *settings_lines(cue, every=True)])
    print("combined presets:")
    for name in COMBINED_PRESETS:
        stack = CUE_PRESETS[name]
        extras = ", ".join(part for part in name.split("+") if part in EXTRA_CUES)
        core = f"the {stack.style.name} style's cue" if stack.style is not None else "no core cue"
        print(f"  {name:{width}s}{extras}, under {core}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``aimbot`` command with every subcommand registered."""
    from aimbot import __version__
    from aimbot.datasets import cli as datasets_cli
    from aimbot.robot import cli as robot_cli
    from aimbot.sim import cli as sim_cli
    from aimbot.sim import libero_cli
    from aimbot.viewer import cli as viewer_cli

    parser = AimbotParser(prog="aimbot", description="AimBot visual cues for robot camera images.")
    parser.add_argument("--version", action="version", version=f"aimbot {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=AimbotParser)

    render = commands.add_parser(
        "render",
        help="draw the cue on one frame from files",
        description="Draw a shooting line (fixed camera) or reticle (wrist camera) on one "
        "RGB image, given aligned depth, the camera and the end-effector as JSON "
        "(formats in docs/conventions.md).",
    )
    render.add_argument("--rgb", required=True, help="RGB image (PNG/JPEG)")
    render.add_argument(
        "--depth", required=True, help="aligned depth: .npy in metres, or 16-bit PNG with --depth-scale"
    )
    render.add_argument("--depth-scale", type=float, default=None,
                        help="metres per depth unit, RealSense: 0.001 (default: none, depth in metres)")  # fmt: skip
    render.add_argument("--camera", required=True, help='camera JSON: {"K", "width", "height", "cam_from_world"|...}')
    render.add_argument("--ee", required=True, help='end-effector JSON: {"position", "quat", "quat_order", "is_open"}')
    render.add_argument("--kind", choices=("fixed", "wrist"), default="fixed", help="shooting line or reticle")
    render.add_argument("--style", default="default", help=STYLE_HELP)
    render.add_argument("--history", help="past end-effector positions (T, 3), world metres: .npy or JSON list "
                        "(default: none)")  # fmt: skip
    render.add_argument("--chunk", help="predicted actions (T, D >= 3) for the chunk cues: .npy or JSON list "
                        "(default: none)")  # fmt: skip
    render.add_argument("--world-from-base", help="robot base pose (4, 4) in the world: .npy or JSON list "
                        "(default: the identity)")  # fmt: skip
    render.add_argument(
        "--resize-camera",
        action="store_true",
        help="scale K when the image size differs from the camera's width/height",
    )
    render.add_argument("--out", required=True, help="output PNG")
    render.set_defaults(func=_render)

    styles = commands.add_parser("styles", help="list the style presets and extra cues")
    styles.add_argument(
        "--verbose",
        action="store_true",
        help="also print the settings, one a line: all of default's and of each extra cue's, "
        "what differs from default for the other styles",
    )
    styles.add_argument("--names", action="store_true", help="print the names only, one per line")
    styles.set_defaults(func=_styles)

    example = commands.add_parser(
        "example",
        help="write a synthetic frame (rgb.png, depth.npy, camera.json, ee.json) to try aimbot render on",
        description="Write a small synthetic table-top frame (aimbot.synthetic: a box on a table, the gripper "
        "above it) as the four files aimbot render reads: rgb.png, depth.npy (metres), camera.json, ee.json; then "
        "print the aimbot render command that draws its shooting line. Needs no simulator.",
    )
    example.add_argument("folder", help="folder to write the files into (created when missing)")
    add_size_argument(example, "256", "image size")
    example.set_defaults(func=_example)

    for module in (sim_cli, libero_cli, datasets_cli, robot_cli, viewer_cli):
        module.add_commands(commands)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``aimbot`` command; returns the exit code.

    Exit codes: 0 done, 2 bad input or a refused write (one ``error:`` line naming the argument and the fix, no
    traceback), 130 interrupted; ``aimbot demo`` uses 3 when no offscreen OpenGL is available.
    """
    from aimbot.datasets.episode import DatasetError

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except (InputError, DatasetError, OSError) as error:  # bad input, or the file system refused a write
        return report_error(args.command, error)
    except KeyboardInterrupt:
        print(f"aimbot {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
