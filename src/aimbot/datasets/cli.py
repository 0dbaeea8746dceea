"""``aimbot inspect`` (and, from :mod:`aimbot.datasets.job_cli`, ``augment`` / ``regenerate``).

Imports only the standard library at import time.
"""

from __future__ import annotations

import argparse
import importlib.util
from typing import Any


def _inspect(args: argparse.Namespace) -> int:
    from aimbot.datasets.inspect import inspect_dataset, write_spec_template
    from aimbot.errors import fail

    if args.write_spec is not None:
        if args.spec is not None:
            raise fail("--write-spec", "writes a template from the dataset alone", "drop --spec (or --write-spec)")
        print(write_spec_template(args.dataset, args.write_spec))
        return 0
    text, problems = inspect_dataset(args.dataset, args.spec)
    print(text)
    if problems:
        count = f"{len(problems)} problem{'s' if len(problems) > 1 else ''}, listed above"
        argument, spec = ("--spec", args.spec) if args.spec is not None else ("dataset", "its own aimbot.drawable.spec")
        raise fail(argument, f"{spec} does not fit {args.dataset} ({count}; first: {problems[0]})",
                   "fix the keys, shapes or orientations it names (the table above lists the features)")  # fmt: skip
    return 0


def add_commands(subparsers: Any) -> None:
    """Register ``inspect`` (and the job commands when :mod:`aimbot.datasets.job_cli` exists)."""
    p = subparsers.add_parser(
        "inspect",
        help="list a dataset's features and check a spec against them",
        description="List a dataset's features (name, kind, dtype, per-frame shape), its episodes and "
        "frames; with --spec, check that every key the spec names exists with the right shape, that each "
        "camera's orientation agrees with the image layout the dataset records, and, on frames of the first "
        "episode, that the end-effector projected in that orientation lands on the gripper in depth. "
        "Exit code 0: fine, 2: the dataset cannot be read or the spec does not fit (one error line naming "
        "the first problem; the report lists them all).",
    )
    p.add_argument("dataset", help="robomimic/LIBERO .hdf5 file or LeRobot dataset directory (v2.1 or v3.0)")
    p.add_argument("--spec", default=None, help="TOML spec mapping the dataset's keys to AimBot's inputs "
                   "(default: none, list the features only)")  # fmt: skip
    p.add_argument(
        "--write-spec", default=None, metavar="SPEC.toml",
        help="write a spec template guessed from the dataset's features (cameras, depth, K, poses, EE, gripper); "
        'values only a person can know are "TODO: ..." and refused until filled in (default: none)',
    )  # fmt: skip
    p.set_defaults(func=_inspect)
    if importlib.util.find_spec("aimbot.datasets.job_cli") is not None:
        from aimbot.datasets import job_cli

        job_cli.add_commands(subparsers)
