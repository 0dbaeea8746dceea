"""Readable text of the settings dataclasses (styles, extra cues, trace settings) and of unknown preset names.

A style holds some thirty settings, most of them the defaults: its text names only the settings that differ
from its class's defaults, so ``help(aimbot.shooting_line)`` shows ``style=Style(name='default')`` and a
preset's text says what makes it that preset. Such a text is still Python that rebuilds the value.
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Iterable
from typing import Any, TypeVar

from aimbot.errors import InputError

V = TypeVar("V")


def _default_of(field: dataclasses.Field[Any]) -> Any:
    if field.default is not dataclasses.MISSING:
        return field.default
    if field.default_factory is not dataclasses.MISSING:
        return field.default_factory()
    return dataclasses.MISSING


def changed_fields(value: Any, reference: Any = None, every: bool = False) -> list[tuple[str, Any]]:
    """``(name, value)`` of the fields of the dataclass instance ``value`` that differ from ``reference``'s
    (another instance of its class; by default each field's own default), in field order; all of them
    when ``every``.

    Fields without a default and those named in the class attribute ``always_shown`` are always listed;
    fields declared with ``repr=False`` never are.
    """
    always = getattr(type(value), "always_shown", ())
    changed = []
    for field in dataclasses.fields(value):
        if not field.repr:
            continue
        current = getattr(value, field.name)
        default = _default_of(field) if reference is None else getattr(reference, field.name)
        if every or field.name in always or default is dataclasses.MISSING or current != default:
            changed.append((field.name, current))
    return changed


def settings_repr(value: Any) -> str:
    """``ClassName(field=value, ...)`` of the fields :func:`changed_fields` lists: the ``__repr__`` of the
    settings dataclasses (``Style(name='bullseye', reticle_shape='bullseye')``)."""
    fields = ", ".join(f"{name}={current!r}" for name, current in changed_fields(value))
    return f"{type(value).__name__}({fields})"


def settings_lines(value: Any, reference: Any = None, every: bool = False) -> list[str]:
    """``"field = value"`` lines of the settings of ``value`` that differ from ``reference`` (by default from
    the class's defaults; all of them when ``every``), one a line, a nested settings dataclass's own settings
    as ``trace.step_m`` lines (``aimbot styles --verbose``)."""
    lines = []
    for name, current in changed_fields(value, reference, every):
        nested_reference = None if reference is None else getattr(reference, name)
        # A nested settings dataclass (a style's trace) one setting a line too, where it has a counterpart.
        if type(current).__repr__ is settings_repr and (every or type(nested_reference) is type(current)):
            lines += [f"{name}.{line}" for line in settings_lines(current, nested_reference, every)]
        else:
            lines.append(f"{name} = {current!r}")
    return lines


class UnknownNameError(InputError, KeyError):
    """A name that is no preset (an :class:`~aimbot.InputError` that is also a ``KeyError``, as a missing
    dict key is): the message says which names are near it and lists every known name."""

    def __str__(self) -> str:  # KeyError's own quotes the message as a key
        return str(self.args[0])


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the known names nearest ``name`` (up to three), or ``""`` when none is near."""
    near = difflib.get_close_matches(name, list(known), n=3, cutoff=0.6)
    if not near:
        return ""
    return f" (did you mean {' or '.join(repr(candidate) for candidate in near)}?)"


class PresetTable(dict[str, V]):
    """The presets of one kind by name: a ``dict`` whose missing names raise :class:`UnknownNameError`
    naming the nearest names and listing every name, its own and those of the tables ``related`` to it
    (the core styles' table lists the cue stacks too, which other functions draw).

    Attributes:
        label: the table's public name (``"aimbot.PRESETS"``), naming a missing key as ``label[name]``.
        what: what one of its names is, for messages (``"a core style preset"``).
        related: tables of other names a user may mean, listed after this table's own.
    """

    def __init__(self, label: str, what: str, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.label = label
        self.what = what
        self.related: list[PresetTable[Any]] = []

    def __missing__(self, name: str) -> V:
        raise self.unknown(name, f"{self.label}[{name!r}]")

    def unknown(self, name: object, argument: str) -> UnknownNameError:
        """The error for ``name``, not in this table, as the value of ``argument``."""
        owner = next((table for table in self.related if isinstance(name, str) and name in table), None)
        if owner is not None:
            problem = f"is {name!r}, {owner.what}, not {self.what}"
        else:
            known = dict.fromkeys([*self, *(key for table in self.related for key in table)])
            near = did_you_mean(name, known) if isinstance(name, str) else ""
            problem = f"is {name!r}, not {self.what}{near}"
        return UnknownNameError(f"{argument}: {problem}; {self.listing()}")

    def listing(self) -> str:
        """``use one of ...``: every name of this table, then those the related tables add."""
        text = f"use one of {', '.join(self)}"
        for table in self.related:
            extra = [key for key in table if key not in self]
            if extra:
                text += f" (or {table.what}, {table.label}: {', '.join(extra)})"
        return text
