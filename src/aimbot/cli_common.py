"""What every ``aimbot`` subcommand shares: the error line, the help formatter that shows every default, the one
spelling of each common flag (``--size``, ``--quiet``, ``--style``) with the old spellings as hidden aliases.

Imports only the standard library at import time: the top-level :mod:`aimbot.cli` and the subcommand modules
(:mod:`aimbot.datasets.job_cli`, :mod:`aimbot.sim.cli`, ...) all import this module, and it imports none of them.
"""

from __future__ import annotations

import argparse
import difflib
import os
import sys
from collections.abc import Sequence
from typing import Any, NoReturn

STYLE_HELP = (
    "style preset: default, plain_color, grasp_sense, fixed_length, small_scale, bullseye, random, "
    "calibration_noise, aimbot_libero, official_libero, official_libero_regen; or core style and extra cues "
    "joined with '+', e.g. default+trajectory+chunk (aimbot styles lists them)"
)


class DefaultsHelpFormatter(argparse.HelpFormatter):
    """Appends ``(default: X)`` to the help of every option whose default is a value and whose help does not
    already say what the default is; flags (``store_true``), ``None`` defaults and suppressed help stay as
    written (their help says what leaving them out does)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        text = action.help or ""
        default = action.default
        shown = (
            text != argparse.SUPPRESS
            and "(default" not in text
            and action.option_strings
            and default is not None
            and default is not argparse.SUPPRESS
            and not isinstance(default, bool)
            and action.nargs != 0
        )
        if not shown:
            return action.help
        value = ",".join(map(str, default)) if isinstance(default, list | tuple) else default
        return f"{text} (default: {value})"


class AimbotParser(argparse.ArgumentParser):
    """The ``aimbot`` command's parser class, its subcommands' too: :class:`DefaultsHelpFormatter` for every
    help text, and argparse's own errors (a missing argument, a bad ``--size``) as the one documented line
    ``aimbot <command>: error: <argument>: <problem>; <fix>`` with exit code 2."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", DefaultsHelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        """Print ``message`` as the one error line (no usage block) and exit with 2."""
        text = message.removeprefix("argument ")  # "argument --size: ..." -> "--size: ..."
        required = "the following arguments are required: "
        if text.startswith(required):
            text = f"{text.removeprefix(required)}: missing; pass them"
        if ";" not in text:
            text += f"; see {self.prog} --help"
        self.exit(2, f"{self.prog}: error: {' '.join(text.split())}\n")

    def parse_args(self, args: Sequence[str] | None = None, namespace: Any = None) -> Any:  # type: ignore[override]
        """argparse's, but an unknown option is refused by its subcommand's parser, with the nearest option."""
        parsed, unknown = self.parse_known_args(args, namespace)
        if unknown:
            self._command_parser(parsed).refuse_unknown(unknown)
        return parsed

    def _command_parser(self, parsed: argparse.Namespace) -> AimbotParser:
        """The parser of the subcommand ``parsed`` ran (this one when there is none)."""
        for action in self._actions:
            if isinstance(action, argparse._SubParsersAction):
                chosen = action.choices.get(getattr(parsed, action.dest, None) or "")
                if isinstance(chosen, AimbotParser):
                    return chosen._command_parser(parsed)
        return self

    def refuse_unknown(self, unknown: Sequence[str]) -> NoReturn:
        """Exit with the one error line for arguments no option of this parser takes, naming the nearest
        documented option (hidden aliases are not offered)."""
        first = unknown[0]
        options = [o for a in self._actions if a.help != argparse.SUPPRESS for o in a.option_strings]
        nearest = difflib.get_close_matches(first.split("=", 1)[0], options, n=1)
        fix = f"did you mean {nearest[0]}?" if nearest else f"see {self.prog} --help"
        if first.startswith("-"):
            self.error(f"{first.split('=', 1)[0]}: is not an option of {self.prog}; {fix}")
        self.error(f"{' '.join(unknown)}: extra argument(s) of {self.prog}; see {self.prog} --help")


def report_error(command: str, error: BaseException) -> int:
    """Print ``aimbot <command>: error: <argument>: <problem>; <fix>`` as one line on stderr; returns 2.

    Every command reports bad input through this (the file system's refusals, :class:`OSError`, too), so the
    format and the exit code are the same everywhere. A worker's traceback (a failure that is not bad input)
    travels as a note of the error (:data:`TRACEBACK_NOTE`), printed below the line only when the environment
    variable ``AIMBOT_TRACEBACK`` is set.
    """
    from aimbot.errors import TRACEBACK_NOTE, describe_os_error

    text = describe_os_error(error) if isinstance(error, OSError) else str(error)
    message = " ".join(text.split())  # one line, whatever the message holds
    notes = [note for note in getattr(error, "__notes__", ()) if note.startswith(TRACEBACK_NOTE)]
    if notes and not os.environ.get("AIMBOT_TRACEBACK"):
        message += " (set AIMBOT_TRACEBACK=1 to print the worker's traceback)"
    print(f"aimbot {command}: error: {message}", file=sys.stderr)
    if notes and os.environ.get("AIMBOT_TRACEBACK"):
        print("\n".join(notes), file=sys.stderr)
    return 2


def parse_size(text: str) -> tuple[int, int]:
    """``"256"`` -> ``(256, 256)``; ``"80x64"`` -> ``(80, 64)``: image ``(width, height)`` in pixels, each >= 1.

    The ``type=`` of every ``--size`` flag, so a bad size is an argparse error naming the flag.

    Raises:
        argparse.ArgumentTypeError: not one or two positive integers.
    """
    parts = text.lower().split("x")
    values = [int(part) for part in parts if part.strip().isdigit()] if len(parts) <= 2 else []
    if len(values) != len(parts) or not values or min(values) < 1:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not an image size; pass one positive number (square) or WIDTHxHEIGHT, e.g. 256 or 320x240"
        )
    return (values[0], values[0]) if len(values) == 1 else (values[0], values[1])


def parse_libero_task(text: str) -> tuple[str, int]:
    """``"libero_object:0"`` -> ``("libero_object", 0)``: a LIBERO task as ``SUITE:TASK_ID``, the ``type=`` of every
    ``--task`` flag that names one.

    Raises:
        argparse.ArgumentTypeError: not ``SUITE:TASK_ID`` with a non-negative integer id.
    """
    suite, _, task_id = text.partition(":")
    if not suite or not task_id.isdigit():
        raise argparse.ArgumentTypeError(f"{text!r} is not a LIBERO task; pass SUITE:TASK_ID, e.g. libero_object:0")
    return suite, int(task_id)


def add_size_argument(parser: argparse.ArgumentParser, default: str, what: str) -> None:
    """``--size N|WIDTHxHEIGHT`` (parsed to ``args.size = (width, height)``); ``what`` says which images."""
    parser.add_argument("--size", type=parse_size, default=default, metavar="N|WxH",
                        help=f"{what}: N (square) or WIDTHxHEIGHT in pixels (default: {default})")  # fmt: skip


def add_hidden_alias(parser: argparse.ArgumentParser, old: str, dest: str, **kwargs: Any) -> None:
    """The old spelling ``old`` of a flag, still accepted and stored in ``dest``, but not shown in ``--help``
    (one documented name per idea)."""
    kwargs.setdefault("default", argparse.SUPPRESS)  # the documented flag's default stands unless the alias is given
    parser.add_argument(old, dest=dest, help=argparse.SUPPRESS, **kwargs)


def add_quiet_argument(parser: argparse.ArgumentParser, help: str = "no progress bar", old: bool = False) -> None:
    """``--quiet``, the one flag that hides progress bars; ``old`` keeps ``--no-progress`` as a hidden alias."""
    parser.add_argument("--quiet", action="store_true", help=help)
    if old:
        add_hidden_alias(parser, "--no-progress", "quiet", action="store_true")
