"""Headless OpenGL for MuJoCo: pick a backend before mujoco/robosuite are imported, explain failures.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is imported (robosuite sets it to ``egl`` itself when it
is unset), so :func:`configure_headless_gl` must run before the first ``import mujoco`` / ``robosuite``.
"""

from __future__ import annotations

import ctypes.util
import os
import sys
from collections.abc import Callable, MutableMapping

INSTALL_HINT = (
    "MuJoCo cannot render offscreen: install a headless OpenGL library, e.g. as root "
    "`apt-get install libosmesa6` (software rendering, MUJOCO_GL=osmesa) or "
    "`apt-get install libegl1` (GPU rendering, MUJOCO_GL=egl), then run again."
)

# MUJOCO_GL value -> the shared library it needs.
BACKEND_LIBRARIES = {"osmesa": "OSMesa", "egl": "EGL"}


class GLUnavailableError(RuntimeError):
    """No working offscreen OpenGL backend; the message says what to install."""


def configure_headless_gl(
    environ: MutableMapping[str, str] | None = None,
    find_library: Callable[[str], str | None] = ctypes.util.find_library,
    platform: str = sys.platform,
) -> str | None:
    """Choose ``MUJOCO_GL`` when it is unset and there is no display; return the backend in effect.

    An explicit ``MUJOCO_GL`` is kept. On Linux without ``DISPLAY``/``WAYLAND_DISPLAY``: ``osmesa`` when
    ``libOSMesa`` is found, else ``egl`` when ``libEGL`` is found, else :class:`GLUnavailableError`
    naming the Debian packages. ``PYOPENGL_PLATFORM`` is set to match. With a display (or off Linux)
    nothing is changed and None is returned (MuJoCo picks its default).

    Args:
        environ: environment to read and update (default ``os.environ``).
        find_library: ``ctypes.util.find_library`` (replaceable for tests).
        platform: ``sys.platform``.
    """
    env = os.environ if environ is None else environ
    if env.get("MUJOCO_GL"):
        return env["MUJOCO_GL"]
    if not platform.startswith("linux") or env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"):
        return None
    for backend, library in BACKEND_LIBRARIES.items():
        if find_library(library):
            env["MUJOCO_GL"] = backend
            env.setdefault("PYOPENGL_PLATFORM", backend)
            return backend
    raise GLUnavailableError(INSTALL_HINT)


def explain_render_failure(error: BaseException) -> str:
    """A message for an exception raised while creating a MuJoCo render context, with the install hint."""
    backend = os.environ.get("MUJOCO_GL", "<unset>")
    return f"offscreen rendering failed with MUJOCO_GL={backend} ({type(error).__name__}: {error}). {INSTALL_HINT}"
