"""Errors raised by aimbot."""


class InputError(ValueError):
    """An argument has the wrong shape, dtype or value.

    The message names the argument and says how to fix it, e.g.
    ``depth: integer dtype uint16 needs depth_scale (metres per unit, RealSense: 0.001)``.
    """


def fail(argument: str, problem: str, fix: str) -> InputError:
    """Build an :class:`InputError` whose message names ``argument``, the problem and the fix."""
    return InputError(f"{argument}: {problem}; {fix}")
