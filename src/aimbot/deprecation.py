"""Old call forms of the public functions, kept working with a :class:`DeprecationWarning`.

One signature shape holds for every public function (docs/conventions.md, "One signature shape"): the data
positionally (images, depth, camera, end-effector), every option by keyword only, the style always named
``style``. Earlier releases took some options positionally and named the style ``cues`` in some functions;
:func:`old_positional` maps those calls onto the new form and says so once per call site.
"""

from __future__ import annotations

import functools
import inspect
import warnings
from collections.abc import Callable
from typing import Any, TypeVar

F = TypeVar("F", bound=Callable[..., Any])


def warn_deprecated(old: str, new: str, stacklevel: int = 3) -> None:
    """Emit the :class:`DeprecationWarning` of an old call form: ``old`` is what was called, ``new`` the fix."""
    warnings.warn(f"{old} is deprecated; {new}", DeprecationWarning, stacklevel=stacklevel)


def old_positional(*moved: str, renamed: dict[str, str] | None = None) -> Callable[[F], F]:
    """Accept the old call form of a function whose options became keyword-only.

    ``moved``: the keyword-only parameters, in the order the old signature took them positionally after the
    function's positional parameters. ``renamed``: old keyword name -> new name (``{"cues": "style"}``).
    A call in the new form costs one length test and one dict test; an old one is rewritten and warns.
    """
    renames = dict(renamed or {})

    def decorate(function: F) -> F:
        parameters = inspect.signature(function).parameters.values()
        positional = sum(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD) for p in parameters)
        name = function.__name__

        def rewritten(args: tuple[Any, ...], kwargs: dict[str, Any]) -> tuple[tuple[Any, ...], dict[str, Any]]:
            extra = args[positional:]
            if len(extra) > len(moved):
                raise TypeError(
                    f"{name}() takes at most {positional + len(moved)} positional arguments ({len(args)} given)"
                )
            kwargs = dict(kwargs)
            notes = []
            if extra:
                names = moved[: len(extra)]
                for key, value in zip(names, extra, strict=True):
                    if key in kwargs:
                        raise TypeError(f"{name}() got multiple values for argument {key!r}")
                    kwargs[key] = value
                notes.append(f"pass {', '.join(f'{key}=' for key in names)} by keyword")
            for old, new in renames.items():
                if old in kwargs:
                    if new in kwargs:
                        raise TypeError(f"{name}() got both {old}= and {new}=; pass {new}= alone")
                    kwargs[new] = kwargs.pop(old)
                    notes.append(f"pass {new}= instead of {old}=")
            warn_deprecated(f"this call form of aimbot's {name}()", "; ".join(notes), stacklevel=4)
            return args[:positional], kwargs

        @functools.wraps(function)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            if len(args) > positional or (renames and kwargs and not renames.keys().isdisjoint(kwargs)):
                args, kwargs = rewritten(args, kwargs)
            return function(*args, **kwargs)

        return wrapper  # type: ignore[return-value]

    return decorate
