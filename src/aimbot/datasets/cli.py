"""``aimbot inspect`` (and, from :mod:`aimbot.datasets.job_cli`, ``augment`` / ``regenerate``).

Imports only the standard library at import time.
"""

from __future__ import annotations

import argparse
import importlib.util
import sys
from typing import Any


def _inspect(args: argparse.Namespace) -> int:
    from aimbot.datasets.episode import DatasetError
    from aimbot.datasets.inspect import inspect_dataset

    try:
        text, problems = inspect_dataset(args.dataset, args.spec)
    except DatasetError as e:
        print(f"aimbot inspect: {e}", file=sys.stderr)
        return 2
    print(text)
    return 1 if problems else 0


def add_commands(subparsers: Any) -> None:
    """Register ``inspect`` (and the job commands when :mod:`aimbot.datasets.job_cli` exists)."""
    p = subparsers.add_parser(
        "inspect",
        help="list a dataset's features and check a spec against them",
        description="List a dataset's features (name, kind, dtype, per-frame shape), its episodes and "
        "frames; with --spec, check that every key the spec names exists with the right shape. "
        "Exit code 0: fine, 1: the spec does not fit, 2: the dataset cannot be read.",
    )
    p.add_argument("dataset", help="robomimic/LIBERO .hdf5 file or LeRobot dataset directory (v2.1 or v3.0)")
    p.add_argument("--spec", default=None, help="TOML spec mapping the dataset's keys to AimBot's inputs")
    p.set_defaults(func=_inspect)
    if importlib.util.find_spec("aimbot.datasets.job_cli") is not None:
        from aimbot.datasets import job_cli

        job_cli.add_commands(subparsers)
