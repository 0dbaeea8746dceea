"""The docs name only commands and flags that exist: every ``aimbot <command>`` in README.md and docs/*.md (code blocks
and inline code) answers ``--help``, and every ``--flag`` they name for a command is one of that command's documented
options (a flag the docs give a command that lacks it, or an old spelling kept only as a hidden alias, fails)."""

from __future__ import annotations

import argparse
import re
from dataclasses import dataclass
from pathlib import Path

import pytest

from aimbot.cli import build_parser, main

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

COMMAND = re.compile(r"(?<![\w./-])aimbot ([a-z][a-z0-9-]*)")
FLAG = re.compile(r"(?<![\w-])(--[a-z][a-z0-9-]*)")
# Code whose flags belong to another program (python scripts, make, pip, ...), not to aimbot.
OTHER_PROGRAM = re.compile(r"^\s*(?:\$ )?(?:python3?|pip|make|uv|ray|rerun|git|ffmpeg|bash|[\w./-]+\.py)\s")
FENCE = re.compile(r"^\s*```(\w*)")
ANY_COMMAND = ("*",)  # a bare flag in a paragraph that names no command: some command must document it
PARAGRAPH_START = re.compile(r"^\s*(?:[-*] |\d+\. |#|\|)")


@dataclass(frozen=True)
class Mention:
    """A command (``flag`` None) or a flag the docs give it, where it stands. A bare flag (inline code such as
    ``--limit K`` in prose) is given to ``commands``: those the paragraph names (one must document it)."""

    command: str | None
    flag: str | None
    where: str
    commands: tuple[str, ...] = ()


def _code_mentions(code: str, where: str) -> list[Mention]:
    """The commands of one code line or inline code span and the flags after each; none of another program's."""
    commands = list(COMMAND.finditer(code))
    mentions = [Mention(match.group(1), None, where) for match in commands]
    stop = re.search(r"\s#\s", code)  # a shell comment names no flags
    for match in FLAG.finditer(code[: stop.start()] if stop else code):
        before = [c for c in commands if c.start() < match.start()]
        if before:
            mentions.append(Mention(before[-1].group(1), match.group(1), where))
        elif code.lstrip().startswith("--"):
            mentions.append(Mention(None, match.group(1), where))
    return mentions


def _paragraph_mentions(spans: list[tuple[str, str]]) -> list[Mention]:
    """The mentions of a paragraph's inline code ``(span, where)``: bare flags go to the paragraph's commands (to
    any command where it names none: a table row of flags), and are left out where the paragraph also shows
    another program (a script's flags)."""
    found = [m for span, where in spans for m in _code_mentions(span, where)]
    commands = tuple(dict.fromkeys(m.command for m in found if m.command is not None))
    other = any(OTHER_PROGRAM.match(span) and not COMMAND.search(span) for span, _ in spans)
    return [
        m if m.command is not None else Mention(None, m.flag, m.where, commands or ANY_COMMAND)
        for m in found
        if m.command is not None or not other
    ]


def doc_mentions(path: Path) -> list[Mention]:
    """Every command and flag ``path`` names in its code blocks (shell, not Python) and inline code."""
    mentions: list[Mention] = []
    fence: str | None = None
    joined = ""
    spans: list[tuple[str, str]] = []
    for number, line in enumerate(path.read_text().splitlines(), 1):
        where = f"{path.relative_to(ROOT)}:{number}"
        opened = FENCE.match(line)
        if opened:
            fence = None if fence is not None else opened.group(1) or "text"
            joined = ""
            continue
        if fence is not None:
            if fence not in ("python", "py", "toml", "json", "yaml"):
                joined += line.rstrip("\\")
                if not line.endswith("\\"):
                    mentions += _code_mentions(joined, where)
                    joined = ""
            continue
        if not line.strip() or PARAGRAPH_START.match(line):  # a new paragraph, list item or heading
            mentions += _paragraph_mentions(spans)
            spans = []
        spans += [(span, where) for span in re.findall(r"`([^`]+)`", line)]
    return mentions + _paragraph_mentions(spans)


def all_mentions() -> list[Mention]:
    return [mention for path in DOCS for mention in doc_mentions(path)]


def documented_flags(parser: argparse.ArgumentParser) -> set[str]:
    return {s for a in parser._actions if a.help != argparse.SUPPRESS for s in a.option_strings}


def subcommands() -> dict[str, argparse.ArgumentParser]:
    action = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_the_docs_name_commands():
    """The collector finds what the README shows (so the checks below check something)."""
    found = all_mentions()
    commands = {m.command for m in found if m.flag is None}
    assert {"render", "demo", "regenerate", "augment", "inspect", "view", "check-calibration"} <= commands
    assert "--workers" in {m.flag for m in found if m.command == "augment"}
    assert len([m for m in found if m.flag is not None]) > 40
    assert [m.flag for m in _code_mentions("aimbot demo --size 128 # not --view", "x") if m.flag] == ["--size"]
    assert _code_mentions("python bench.py --frames 200", "x") == []
    prose = [("aimbot augment", "a"), ("--limit K", "b")]
    assert _paragraph_mentions(prose)[-1] == Mention(None, "--limit", "b", ("augment",))
    assert _paragraph_mentions([*prose, ("python bench.py", "c")]) == [Mention("augment", None, "a")]


@pytest.mark.parametrize("command", sorted({m.command for m in all_mentions() if m.command is not None}))
def test_every_command_the_docs_name_answers_help(command, capsys):
    with pytest.raises(SystemExit) as done:
        main([command, "--help"])
    assert done.value.code == 0, f"aimbot {command}, named in the docs, is not a command"
    assert f"usage: aimbot {command}" in capsys.readouterr().out


def test_every_flag_the_docs_name_exists_for_its_command():
    parsers = subcommands()

    def documented(mention: Mention) -> bool:
        owners = (mention.command,) if mention.command is not None else mention.commands
        if owners == ANY_COMMAND:
            owners = tuple(parsers)
        return any(owner in parsers and mention.flag in documented_flags(parsers[owner]) for owner in owners)

    wrong = [
        f"{m.where}: aimbot {m.command or '/'.join(m.commands)} {m.flag}"
        for m in all_mentions()
        if m.flag is not None and not documented(m)
    ]
    assert not wrong, "the docs name flags these commands do not document:\n" + "\n".join(wrong)
