"""Headless OpenGL for MuJoCo: pick a backend before mujoco/robosuite are imported, explain failures.

MuJoCo reads ``MUJOCO_GL`` once, when ``mujoco`` is imported (robosuite sets it to ``egl`` itself when it
is unset), so :func:`configure_headless_gl` must run before the first ``import mujoco`` / ``robosuite``.
"""

from __future__ import annotations

import ctypes.util
import os
import sys
from collections.abc import Callable, MutableMapping
from typing import Any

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


def fix_robosuite_render_contexts() -> None:
    """Make every robosuite render context bind its own OpenGL context before rendering and before freeing.

    robosuite 1.5's ``MjRenderContext`` renders into whatever OpenGL context is current, and its
    ``__del__`` frees MuJoCo's GL objects (framebuffers, textures: ``mjr_freeContext`` deletes them *by
    id*) in whatever context is current. A hard ``env.reset()`` replaces the sim; the old render context
    lingers in a reference cycle until the garbage collector runs, and then deletes the *new* context's
    framebuffer: every later image and depth map is garbage (silently). This patch (idempotent, this
    process only, robosuite's files untouched) binds the owning context first in both places.
    """
    from robosuite.utils import binding_utils

    cls = binding_utils.MjRenderContext
    if getattr(cls, "_aimbot_binds_own_context", False):
        return
    original_render = cls.render
    original_del = cls.__del__

    def render(self: Any, *args: Any, **kwargs: Any) -> Any:
        self.gl_ctx.make_current()
        return original_render(self, *args, **kwargs)

    def __del__(self: Any) -> None:
        try:
            self.gl_ctx.make_current()
        except Exception:  # noqa: BLE001 - a context that cannot be bound is freed as robosuite would
            pass
        original_del(self)

    cls.render = render
    cls.__del__ = __del__
    cls._aimbot_binds_own_context = True
