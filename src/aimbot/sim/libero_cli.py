"""``aimbot libero-eval`` and ``aimbot libero-record``: LIBERO's evaluation with AimBot cues, and scripted
expert demonstrations in LIBERO's released layout (standard library only at import time; run in the LIBERO
environment: ``pip install "aimbot[libero,robot]"`` or ``make libero-venv``)."""

from __future__ import annotations

import argparse
import sys


def _indices(text: str) -> list[int]:
    """``"0-4,7"`` -> ``[0, 1, 2, 3, 4, 7]``."""
    out: list[int] = []
    for part in text.split(","):
        first, _, last = part.partition("-")
        if not first.isdigit() or (last and not last.isdigit()):
            raise argparse.ArgumentTypeError(f"{text!r}: expected indices like 0-4,7")
        out.extend(range(int(first), int(last or first) + 1))
    return out


def square_size(size: tuple[int, int]) -> int:
    """The side of a square ``--size`` (LIBERO renders square images); raises naming ``--size`` otherwise."""
    from aimbot.errors import fail

    if size[0] != size[1]:
        raise fail("--size", f"is {size[0]}x{size[1]}", f"LIBERO renders square images: pass N, e.g. {size[0]}")
    return size[0]


def add_commands(subparsers: argparse._SubParsersAction) -> None:
    """Register ``libero-eval`` and ``libero-record`` on the ``aimbot`` command's subparsers."""
    from aimbot.cli_common import add_hidden_alias, add_quiet_argument, add_size_argument, parse_libero_task, parse_size

    evaluate = subparsers.add_parser(
        "libero-eval",
        help="LIBERO closed-loop evaluation with AimBot cues, policy behind an openpi websocket server",
        description=(
            "Run LIBERO's evaluation protocol (reset, benchmark initial state, 10 settle steps, replan every "
            "--replan-steps) on real LIBERO tasks, drawing AimBot cues on the policy's images. The policy is an "
            "openpi websocket server (--host/--port), or --replay FILE: a loopback server playing back the "
            "actions of a LIBERO HDF5 file from its own initial states (it must score the file's successes). "
            "Writes <out>/<suite>/<id>_<task name>.json (e.g. 00_pick_up_the_..._basket.json), <out>/summary.json "
            "and one mp4 per episode under <out>/videos/<suite>/."
        ),
    )
    evaluate.add_argument("--task", type=parse_libero_task, metavar="SUITE:TASK_ID",
                          help="the LIBERO task, e.g. libero_object:0; with --replay the task the file was recorded "
                          "in (default: none; pass it or --suite)")  # fmt: skip
    evaluate.add_argument("--suite", help="evaluate every task of a suite (libero_spatial, libero_object, ...) "
                          "(default: none; pass it or --task)")  # fmt: skip
    evaluate.add_argument("--host", default="127.0.0.1", help="openpi policy server host")
    evaluate.add_argument("--port", type=int, default=8000, help="openpi policy server port")
    evaluate.add_argument("--replay", help="LIBERO HDF5 file whose actions a loopback server plays back "
                          "(default: none, the policy server at --host/--port)")  # fmt: skip
    evaluate.add_argument("--trials", type=int, default=50, help="episodes per task")
    add_size_argument(evaluate, "256", "render size of both cameras (LIBERO renders square images)")
    add_hidden_alias(evaluate, "--resolution", "size", type=parse_size)
    evaluate.add_argument("--max-steps", type=int, default=None, help="policy steps per episode (default: suite's)")
    evaluate.add_argument("--replan-steps", type=int, default=5, help="actions run per policy answer")
    evaluate.add_argument("--no-augment", action="store_true", help="plain images (the baseline)")
    evaluate.add_argument("--style", default="default", help="style preset (official_libero reproduces the "
                          "official AimBot LIBERO renders) or cue stack, e.g. default+trajectory+chunk_osc (the chunk "
                          "cue previews the rest of the policy's chunk)")  # fmt: skip
    evaluate.add_argument("--open-rule", choices=("action", "finger_qpos"), default=None,
                          help="gripper state of the cues: the last commanded action, or both finger joints "
                          "|qpos| > 0.035 (default: finger_qpos for official_libero, else action)")  # fmt: skip
    evaluate.add_argument("--no-videos", action="store_true", help="write no mp4s")
    evaluate.add_argument("--out", default="libero_eval", help="output folder")
    add_quiet_argument(evaluate, old=True)
    evaluate.set_defaults(func=run_eval_command)

    record = subparsers.add_parser(
        "libero-record",
        help="record the scripted expert's demonstrations of a LIBERO task in LIBERO's released layout",
        description=(
            "Solve a LIBERO pick-and-place task (one On/In goal, e.g. libero_object's 'pick up the X and place it "
            "in the basket') from the benchmark's initial states with a scripted expert reading object poses "
            "from the simulator, and write the successful demos to <out>/<suite>/<task>_demo.hdf5 (128x128)."
        ),
    )
    record.add_argument("--task", type=parse_libero_task, required=True, metavar="SUITE:TASK_ID",
                        help="the LIBERO task, e.g. libero_object:0")  # fmt: skip
    record.add_argument("--states", type=_indices, default="0,1", help="initial states, e.g. 0-4")
    add_size_argument(record, "128", "image size, LIBERO's released 128 (LIBERO renders square images)")
    add_hidden_alias(record, "--resolution", "size", type=parse_size)
    record.add_argument("--out", default="libero_demos", help="output folder")
    add_quiet_argument(record, "no progress bars", old=True)
    record.set_defaults(func=run_record_command)


def run_eval_command(args: argparse.Namespace) -> int:
    """Handler of ``aimbot libero-eval``; returns the exit code."""
    import dataclasses
    from contextlib import ExitStack

    from aimbot.cues import CueStack
    from aimbot.errors import InputError
    from aimbot.sim.gl import configure_headless_gl
    from aimbot.sim.libero import LIBERO_CAMERAS, EvalConfig, evaluate, libero_tasks
    from aimbot.sim.obs import open_rule_for_style
    from aimbot.sim.wrappers import AugmentConfig

    CueStack.resolve(args.style)  # an unknown preset or combination stops here, before the simulator starts
    open_rule = args.open_rule or open_rule_for_style(args.style)
    if (args.task is None) == (args.suite is None):
        raise InputError("pass --task SUITE:TASK_ID or --suite SUITE")
    if args.replay and args.task is None:
        raise InputError("--replay needs --task: the task its file was recorded in")
    configure_headless_gl()
    suite, ids = (args.task[0], [args.task[1]]) if args.task else (args.suite, None)
    tasks = libero_tasks(suite, ids, resolution=square_size(args.size), max_steps=args.max_steps)
    augment_config = AugmentConfig(views=dict(LIBERO_CAMERAS), style=args.style, open_rule=open_rule)
    config = EvalConfig(out_dir=args.out, num_trials_per_task=args.trials, replan_steps=args.replan_steps,
                        augment=not args.no_augment, save_videos=not args.no_videos,
                        augment_config=augment_config)  # fmt: skip
    from aimbot.robot.policy_client import connect_policy

    with ExitStack() as stack:
        host, port = args.host, args.port
        if args.replay:
            from aimbot.robot.policy_server import FakePolicyServer
            from aimbot.sim.libero_expert import ReplayPolicy, read_demo_actions

            actions, init_states = read_demo_actions(args.replay)
            tasks = [dataclasses.replace(tasks[0], initial_states=init_states)]
            replay = ReplayPolicy(actions, chunk=config.replan_steps, skip=config.num_steps_wait)
            server = stack.enter_context(FakePolicyServer(replay, max_requests=10**7))
            host, port = "127.0.0.1", server.port
        policy = connect_policy(host, port)
        if hasattr(policy, "close"):
            stack.callback(policy.close)
        summary = evaluate(tasks, policy, config, progress=not args.quiet)
    print(f"aimbot libero-eval: {summary['successes']}/{summary['episodes']} successes "
          f"({100 * summary['success_rate']:.0f}%); wrote {args.out}/summary.json")  # fmt: skip
    return 0


def run_record_command(args: argparse.Namespace) -> int:
    """Handler of ``aimbot libero-record``; returns the exit code (1 when no demo succeeded)."""
    from aimbot.sim.gl import configure_headless_gl
    from aimbot.sim.libero_expert import record_expert_demos

    configure_headless_gl()
    suite, task_id = args.task
    path, kept = record_expert_demos(suite, task_id, args.states, args.out, resolution=square_size(args.size),
                                     progress=not args.quiet)  # fmt: skip
    if path is None:
        print(f"aimbot libero-record: no successful demo of {suite}:{task_id} from states {args.states}",
              file=sys.stderr)  # fmt: skip
        return 1
    print(f"aimbot libero-record: {len(kept)}/{len(args.states)} successful demos (states {kept}); wrote {path}")
    return 0
