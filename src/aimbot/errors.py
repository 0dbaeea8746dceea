"""Errors raised by aimbot, and the checks of single values that raise them."""

from __future__ import annotations

import difflib
import math
import numbers
import types
from collections.abc import Callable, Iterable, Mapping

import numpy as np


class InputError(ValueError):
    """An argument has the wrong shape, dtype or value.

    The message names the argument and says how to fix it, e.g.
    ``depth: integer dtype uint16 needs depth_scale (metres per unit, RealSense: 0.001)``.
    """


def fail(argument: str, problem: str, fix: str) -> InputError:
    """Build an :class:`InputError` whose message names ``argument``, the problem and the fix."""
    return InputError(f"{argument}: {problem}; {fix}")


class InputTypeError(InputError, TypeError):
    """An argument has the wrong type (an :class:`InputError` that is also a ``TypeError``).

    The message names the argument, the type given and the type wanted, e.g.
    ``camera: is an EndEffector; pass an aimbot.Camera (are camera and ee swapped?)``.
    """


def wrong_type(argument: str, value: object, wanted: str) -> InputTypeError:
    """Build an :class:`InputTypeError` for ``argument`` holding ``value`` where ``wanted`` is expected."""
    return InputTypeError(f"{argument}: is a {type(value).__name__}; pass {wanted}")


def check_instance(value: object, cls: type | types.UnionType | tuple[type, ...], argument: str, wanted: str) -> None:
    """Raise :class:`InputTypeError` naming ``argument`` unless ``value`` is a ``cls``."""
    if not isinstance(value, cls):
        raise wrong_type(argument, value, wanted)


def check_real(value: object, argument: str, fix: str, *, minimum: float | None = None, above: bool = False) -> float:
    """``value`` as a finite ``float``; raises naming ``argument`` otherwise.

    Accepts Python and NumPy numbers (not bools, not strings). With ``minimum``, the value must be
    ``>= minimum`` (``> minimum`` when ``above``).
    """
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Real):
        raise wrong_type(argument, value, f"a number; {fix}")
    number = float(value)
    low = minimum is not None and (number <= minimum if above else number < minimum)
    if not math.isfinite(number) or low:
        raise fail(argument, f"is {value!r}", fix)
    return number


def check_integer(value: object, argument: str, fix: str, *, minimum: int | None = None) -> int:
    """``value`` as an ``int`` (Python or NumPy integer, not a bool), ``>= minimum``; raises naming ``argument``."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, numbers.Integral):
        raise wrong_type(argument, value, f"an integer; {fix}")
    number = int(value)
    if minimum is not None and number < minimum:
        raise fail(argument, f"is {value!r}", fix)
    return number


def check_choice(value: object, choices: tuple[str, ...], argument: str, fix: str) -> str:
    """``value`` itself if it is one of the strings ``choices``; raises naming ``argument`` otherwise."""
    if isinstance(value, str) and value in choices:
        return value
    raise fail(argument, f"is {value!r}", fix)


#: The first words of the note a failure that is not bad input (a bug, a lost worker) carries with its traceback:
#: ``aimbot``'s one-line error report prints such notes only on request (``AIMBOT_TRACEBACK=1``).
TRACEBACK_NOTE = "worker traceback:"


#: The fix of every file system refusal (disk full, file size limit, quota, read-only, no permission, ...).
OS_ERROR_FIX = "check the path, its permissions, the free disk space and the file size limit (ulimit -f)"


def describe_os_error(error: OSError) -> str:
    """``<file>: <reason>; <fix>``: the one-line ``<argument>: <problem>; <fix>`` text of a file system refusal."""
    where = error.filename if error.filename is not None else "output"
    return f"{where}: {error.strerror or type(error).__name__}; {OS_ERROR_FIX}"


def task_failure_detail(error: BaseException) -> str:
    """The one-line text of the error a dataset task raised: bad input's own message (a :class:`ValueError`),
    a file system refusal's :func:`describe_os_error`, else (a bug) the exception's repr."""
    if isinstance(error, OSError):
        return describe_os_error(error)
    return str(error) if isinstance(error, ValueError) else repr(error)


def note_task_traceback(report: BaseException, error: BaseException, traceback_text: str) -> BaseException:
    """``report`` with ``traceback_text`` attached as a :data:`TRACEBACK_NOTE` note when ``error`` is a bug (not
    bad input, not a file system refusal), so the one-line error stays one line and the traceback is there on
    request."""
    if traceback_text and not isinstance(error, ValueError | OSError):
        report.add_note(f"{TRACEBACK_NOTE}\n{traceback_text}")
    return report


def key_path(where: str, key: str) -> str:
    """``where`` and ``key`` joined as a dotted path (``"cameras.front" + "K"`` -> ``"cameras.front.K"``);
    after a file name ending in ``":"`` (``"cell.json:"``) or an empty ``where`` the key stands alone."""
    if not where:
        return key
    return f"{where} {key}" if where.endswith(":") else f"{where}.{key}"


def check_known_keys(
    data: Mapping[str, object],
    known: Iterable[str],
    where: str,
    error: Callable[[str], Exception] = InputError,
) -> None:
    """Raise ``error(message)`` for the first key of ``data`` that is not in ``known``.

    One check for every file a person writes by hand (dataset specs, camera, end-effector and
    calibration files), at every nesting level: an unknown key is a typo until proven otherwise, and
    ignoring it would silently fall back to a default (``kindd = "wrist"`` drawing a shooting line).
    The message names the key path, says whether it is a key or a table, and suggests the closest
    known name (:func:`difflib.get_close_matches`), e.g.
    ``spec.toml: cameras.wrist.kindd: unknown key; did you mean 'kind'? (known here: rgb, depth, ...)``.

    Args:
        data: the parsed mapping (a TOML table, a JSON object).
        known: the keys that mapping may hold, in the order to list them.
        where: the path of ``data`` itself, ``"file: dotted.path"`` (``"spec.toml: cameras.wrist"``),
            ``"file:"`` for a file's top level.
        error: the exception type to raise, built from the message (``InputError``, ``SpecError``).
    """
    names = [str(name) for name in known]
    for key, value in data.items():
        if key in names:
            continue
        what = "table" if isinstance(value, Mapping) else "key"
        close = difflib.get_close_matches(str(key), names, n=1, cutoff=0.6)
        listed = ", ".join(names)
        fix = f"did you mean {close[0]!r}? (known here: {listed})" if close else f"remove it or use one of: {listed}"
        raise error(f"{key_path(where, str(key))}: unknown {what}; {fix}")
