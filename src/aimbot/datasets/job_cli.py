"""``aimbot augment`` and ``aimbot regenerate``: argparse subcommands (standard library imports only)."""

from __future__ import annotations

import argparse
import sys
from typing import Any


def _ray_options(args: argparse.Namespace) -> Any:
    """The :class:`~aimbot.datasets.engines.RayOptions` of the ``--ray-*`` flags."""
    import json

    from aimbot.datasets.engines import RayOptions
    from aimbot.errors import fail

    def parsed(flag: str, text: str | None) -> Any:
        try:
            return None if text is None else json.loads(text)
        except json.JSONDecodeError as error:
            raise fail(flag, f"is not JSON ({error})", "pass e.g. '{\"ssd\": 1}'") from error

    return RayOptions(
        address=args.ray_address, num_cpus=args.ray_cpus, memory_mb=args.ray_memory_mb,
        resources=parsed("--ray-resources", args.ray_resources) or {}, max_retries=args.ray_retries,
        runtime_env=parsed("--ray-runtime-env", args.ray_runtime_env), connect_timeout_s=args.ray_connect_timeout,
    )  # fmt: skip


def _augment(args: argparse.Namespace) -> int:
    from aimbot.datasets.engines import EngineError
    from aimbot.datasets.episode import DatasetError
    from aimbot.datasets.inspect import open_dataset
    from aimbot.datasets.job import augment_dataset, open_sink
    from aimbot.datasets.spec import dataset_spec
    from aimbot.errors import InputError, fail
    from aimbot.kernels import announce_compilation

    try:
        reader = open_dataset(args.source, "source")
        # --spec, else the one the source carries; read before the sink is created
        found = dataset_spec(args.source, args.spec, reader.metadata)
        if found is None:
            raise fail("--spec", f"is missing, and {args.source} carries no spec of its own (no "
                       'aimbot["drawable"]["spec"], no <stem>.aimbot.toml beside it)',
                       f"pass --spec, or write one: aimbot inspect {args.source} --write-spec spec.toml")  # fmt: skip
        spec = found[0]
        writer, layout = open_sink(args.destination, args.format, reader.metadata, layout=args.layout,
                                   images=args.images, source=args.source, spec=spec)  # fmt: skip
        if not args.quiet:
            announce_compilation()
        report = augment_dataset(
            reader, writer, spec, args.style,
            workers=args.workers, engine=args.engine, ray=_ray_options(args), limit=args.limit,
            keep_raw=args.keep_raw, layout=layout, progress=not args.quiet, verify=not args.no_verify,
            output=args.destination, task=args.instruction, allow_nonempty=args.allow_nonempty,
        )  # fmt: skip
    except (DatasetError, InputError, EngineError, OSError) as error:
        from aimbot.cli_common import report_error

        return report_error("augment", error)
    verified = report.verified
    print(
        f"wrote {len(report.written)} episodes ({report.frames} frames, {report.frames_per_s:.1f} frames/s, "
        f"AimBot {100 * report.aimbot_share:.1f}% of the task time), skipped {len(report.skipped)} finished"
        + (
            f"; verified {verified.episodes} episodes, {verified.frames} frames, {verified.exact_columns} exact "
            f"columns, {verified.decoded_videos} videos"
            if verified is not None
            else "; not verified"
        )  # fmt: skip
        + f" -> {args.destination}"
    )
    undrawn = {camera: count for camera, count in report.undrawn_frames.items() if count}
    if undrawn:
        counts = ", ".join(f"{camera} {count} of {report.frames} frames" for camera, count in undrawn.items())
        print(f"aimbot augment: warning: no cue drawn on {counts} (the end-effector behind the camera, outside "
              "the image or hidden in depth; those frames are written as they were)", file=sys.stderr)  # fmt: skip
    return 0


def _regenerate(args: argparse.Namespace) -> int:
    from aimbot.datasets.episode import DatasetError
    from aimbot.datasets.regenerate import (
        RegenerateConfig,
        parse_cameras,
        regenerate_dataset,
        spec_path_for,
    )
    from aimbot.errors import InputError

    try:
        width, height = args.size
        config = RegenerateConfig(cameras=parse_cameras(args.cameras), width=width, height=height, mode=args.mode,
                                  quiet=args.quiet, open_rule=args.open_rule)  # fmt: skip
        report = regenerate_dataset(args.source, args.destination, config, workers=args.workers,
                                    engine=args.engine, ray_address=args.ray_address, limit=args.limit,
                                    progress=not args.quiet, sink_format=args.format, layout=args.layout)  # fmt: skip
    except (DatasetError, InputError, OSError) as error:
        from aimbot.cli_common import report_error

        return report_error("regenerate", error)
    spec = (
        spec_path_for(args.destination) if args.format == "hdf5" else 'its aimbot["drawable"] record (meta/info.json)'
    )
    print(
        f"regenerated {len(report.written)} demos ({report.frames} frames), skipped {len(report.skipped)} "
        f"finished, dropped {len(report.failed_replays)} failed replays {list(report.failed_replays)}, "
        f"{report.noops_dropped} no-op actions -> {args.destination}; spec: {spec}"
    )
    return 0


def _engine_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--workers", type=int, default=None,
                        help="worker processes (default: 1; with --engine ray and a cluster address: "
                        "tasks in flight, as many as the cluster's CPUs take)")  # fmt: skip
    parser.add_argument("--engine", choices=("local", "ray"), default="local",
                        help="local processes or Ray tasks")  # fmt: skip
    parser.add_argument(
        "--ray-address", default=None,
        help="Ray cluster to join: auto, host:6379, ray://head:10001 (default: $RAY_ADDRESS when set, "
        "as under ray job submit, else a local Ray)",
    )  # fmt: skip
    parser.add_argument("--limit", type=int, default=None,
                        help="only the first K episodes, a dry run (default: every episode)")  # fmt: skip


def add_commands(subparsers: Any) -> None:
    """Register ``augment`` and ``regenerate`` on the ``aimbot`` command's subparsers."""
    # imported here: building the parser imports nothing heavy (importing aimbot.cli_common loads aimbot)
    from aimbot.cli_common import STYLE_HELP, add_hidden_alias, add_quiet_argument, add_size_argument

    augment_style_help = STYLE_HELP + "; a chunk cue previews the recorded actions and needs the spec's [actions] table"
    augment = subparsers.add_parser(
        "augment",
        help="write an AimBot-augmented copy of a dataset",
        description="Draw AimBot cues on every frame of a dataset and write it as LeRobot v2.1/v3.0 or "
        "LIBERO/robomimic HDF5. Resumable (re-run the same command after a kill), verified at the end "
        "with independent readers. Exit code 0: done and verified, 2: an error (named episode and key).",
    )
    augment.add_argument("source", help="robomimic/LIBERO .hdf5 file or LeRobot dataset directory")
    augment.add_argument("destination", help="output: LeRobot directory or .hdf5 file")
    augment.add_argument(
        "--spec", default=None,
        help="TOML spec mapping the source's keys, see aimbot inspect --write-spec (default: the spec the source "
        'carries: an augment output\'s aimbot["drawable"]["spec"], or <stem>.aimbot.toml beside a regenerated file)',
    )  # fmt: skip
    augment.add_argument("--style", default="default", help=augment_style_help)
    augment.add_argument("--format", choices=("lerobot-v21", "lerobot-v30", "libero-hdf5", "hdf5"),
                         default="lerobot-v21", help="sink format")  # fmt: skip
    augment.add_argument("--layout", choices=("lerobot", "same", "openpi-libero"), default=None,
                         help="lerobot (default for lerobot-*): LeRobot's feature names (observation.images.<cam>, "
                         "observation.images.<cam>_depth, observation.state, action; what LeRobot's policies, stats "
                         "and editing tools expect), whatever the source's names; same: keep the source's keys, '/' "
                         "included (for tools that read those keys, and for --keep-raw; the hdf5 formats' only "
                         "layout: robomimic's keys, LIBERO's for libero-hdf5); openpi-libero: openpi's LIBERO "
                         "features image, wrist_image, state, actions (LeRobot sinks)")  # fmt: skip
    augment.add_argument(
        "--images",
        choices=("video", "image"),
        default=None,
        help="LeRobot image storage: mp4 video or PNG (default: video; PNG for openpi-libero)",
    )
    augment.add_argument("--keep-raw", action="store_true",
                         help="also keep the unaugmented images as <key>_raw (with --layout same or an hdf5 format: "
                         "LeRobot would take the copy as another camera)")  # fmt: skip
    augment.add_argument("--instruction", default=None,
                         help="language instruction for episodes without one (default: the env name)")  # fmt: skip
    add_hidden_alias(augment, "--task", "instruction")
    augment.add_argument(
        "--allow-nonempty", action="store_true",
        help="write into a destination folder that already holds files no augment of this output wrote "
        "(files at the output's own paths are replaced); by default such a folder is refused. A destination "
        "this job started (its meta/.aimbot_job.json or lock file) is always resumed",
    )  # fmt: skip
    augment.add_argument("--no-verify", action="store_true", help="skip the final verification")
    _engine_arguments(augment)
    add_quiet_argument(augment, "no progress bars, no compile notice")
    ray = augment.add_argument_group("Ray (--engine ray)")
    ray.add_argument("--ray-cpus", type=float, default=1.0, help="CPUs per task")
    ray.add_argument("--ray-memory-mb", type=float, default=None, help="memory per task in MiB (default: no limit)")
    ray.add_argument("--ray-resources", default=None,
                     help="custom resources per task, JSON, e.g. '{\"ssd\": 1}' (default: none)")  # fmt: skip
    ray.add_argument("--ray-retries", type=int, default=3,
                     help="retries of a task whose worker or node died (input errors never)")  # fmt: skip
    ray.add_argument("--ray-runtime-env", default=None,
                     help="runtime_env of the workers, JSON (default: PYTHONPATH to this aimbot on the "
                     "shared file system)")  # fmt: skip
    ray.add_argument("--ray-connect-timeout", type=float, default=10.0,
                     help="seconds to wait for the cluster address to answer")  # fmt: skip
    augment.set_defaults(func=_augment)

    regenerate = subparsers.add_parser(
        "regenerate",
        help="replay robomimic/LIBERO demos in the simulator with depth and cameras",
        description="Replay the demos of a robomimic/LIBERO HDF5 file in robosuite (or LIBERO) and write "
        "a robomimic-layout HDF5 with RGB, metric depth and per-frame camera K / cam_from_world for the "
        "chosen cameras, plus the spec for `aimbot augment` beside it (<stem>.aimbot.toml). Resumable.",
    )
    regenerate.add_argument("source", help="robomimic/LIBERO/robosuite .hdf5 with states, actions, env args")
    regenerate.add_argument("destination", help="output .hdf5 file (a folder for --format lerobot-*)")
    regenerate.add_argument("--format", choices=("hdf5", "lerobot-v30", "lerobot-v21"), default="hdf5",
                            help="hdf5: robomimic layout + spec beside it; lerobot-*: a drawable LeRobot dataset "
                            "(no cues, upright images, float32 depth images, the spec in info.json)")  # fmt: skip
    regenerate.add_argument("--layout", choices=("lerobot", "same"), default=None,
                            help="feature names of a lerobot-* output: lerobot (default): LeRobot's own "
                            "(observation.images.<cam>, observation.images.<cam>_depth, observation.state, action; "
                            "what LeRobot's policies, stats and editing tools expect); same: the regenerated "
                            "file's keys (obs/<cam>_image, ...). hdf5 keeps robomimic's keys")  # fmt: skip
    regenerate.add_argument("--cameras", default="agentview,robot0_eye_in_hand", help="comma-separated camera names")
    add_size_argument(regenerate, "256", "render size of every camera")
    regenerate.add_argument("--mode", choices=("states", "actions"), default="states",
                            help="states: replay stored states (exact); actions: OpenVLA-style action replay "
                            "(10 wait steps, no-ops dropped, failed replays dropped)")  # fmt: skip
    regenerate.add_argument("--open-rule", choices=("action", "finger_qpos"), default="action",
                            help="gripper rule of the written spec: action (commanded gripper action) "
                            "or finger_qpos (official AimBot LIBERO: both finger joints |qpos| > 0.035; "
                            "for aimbot augment --style official_libero)")  # fmt: skip
    _engine_arguments(regenerate)
    add_quiet_argument(regenerate, "no progress bar, no simulator warnings")
    regenerate.set_defaults(func=_regenerate)
