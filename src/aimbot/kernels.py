"""How the core's compiled kernels are built, and what a call runs before they are compiled.

One decorator, :func:`kernel`, gives every kernel the same numba options. Its dispatcher, :class:`Kernel`, is
numba's own but for one thing: a call whose argument types have no machine code yet (in this process or in
numba's on-disk cache) asks :data:`FIRST_CALLS` what to run instead of always compiling on the spot, which
on a fresh install takes longer than the first cue should (tens of seconds on 2 idle cores, minutes on a
busy machine). What it runs depends on ``AIMBOT_KERNELS`` (read at import):

- ``auto`` (default): a warm cache is loaded as numba does (milliseconds). On a cold cache one background
  process per machine compiles every kernel into numba's on-disk cache (:mod:`aimbot.warm`, a file lock
  keeps it to one at a time; other processes wait for it, drawing meanwhile), and until it is done each
  call runs the kernel's *twin*: the very same Python source, uncompiled, calling the twins of the kernels
  it calls. Twins draw the same pixels (tests/test_kernels.py holds them to it) at a few milliseconds to a
  few hundred per view instead of microseconds. Then the process loads the compiled kernels and never
  looks back. A notice says so once, on stderr.
- ``compiled``: compile in the calling process when needed, as plain numba does (the background process
  and :func:`aimbot.warmup` run this way). A compile prints a notice once.
- ``python``: twins only, never compile (debugging a kernel in Python; the tests of the twins).
"""

from __future__ import annotations

import hashlib
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
import types
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO, TypeVar

import numba
import numpy as np
from numba.core.dispatcher import OmittedArg
from numba.core.registry import CPUDispatcher

F = TypeVar("F", bound=Callable[..., Any])

#: The environment variable choosing what a call without compiled code runs: ``auto``, ``compiled``, ``python``.
MODE_VARIABLE = "AIMBOT_KERNELS"
MODES = ("auto", "compiled", "python")
#: At most one compilation per cache at a time: the background compile holds this file locked. Keyed by user and by
#: the cache it fills (numba's cache sits beside this package's sources unless NUMBA_CACHE_DIR moves it), so two
#: checkouts or installs on one machine, which fill different caches, never wait for each other.
_CACHE_KEY = hashlib.sha256(f"{Path(__file__).resolve().parent}|{os.environ.get('NUMBA_CACHE_DIR', '')}".encode())
LOCK_PATH = Path(tempfile.gettempdir()) / (
    f"aimbot-kernels-{os.getuid() if hasattr(os, 'getuid') else 0}-{_CACHE_KEY.hexdigest()[:12]}.lock"
)
#: How often a process drawing with twins checks whether the background compile is done, seconds.
POLL_S = 0.2

#: Every kernel from an empty cache (benchmarks/bench_first_call.py): 289 s on 2 cores under a load of 12-17, where
#: one ``aimbot render``'s share took 88 s (17.6 s on 2 idle cores, so about 5x less idle).
COMPILE_SECONDS = "about a minute on 2 idle cores, minutes on a busy machine"
#: Printed once when a call is about to compile (mode ``compiled``, or a kernel the background one lacks).
COMPILE_NOTICE = "aimbot: compiling the cue kernels once ({seconds}; cached on disk afterwards)..."
#: Printed once when a process starts drawing with the twins while the kernels compile in the background.
BACKGROUND_NOTICE = (
    "aimbot: compiling the cue kernels once ({seconds}; cached on disk afterwards) in the background; "
    "until then the uncompiled kernels draw the same cues, slower"
)

_KERNELS: dict[Kernel, bool] = {}  # every kernel, in definition order: whether it is inlined

#: The modules that define kernels. numba keys a kernel's cache on its own file's timestamp and size, but a kernel's
#: compiled code includes the kernels it calls from other files: after an edit of draw.py, render.py's cached
#: kernels would still draw with the old code. So every kernel's cache is keyed on all of these files
#: (:func:`_key_on_every_kernel_module`); tests/test_kernels.py checks the list against the sources.
KERNEL_MODULES = ("camera", "cues", "draw", "end_effector", "geometry", "kernels", "render", "stream", "trace")
_KERNEL_SOURCES_STAMP = tuple(
    (stat.st_mtime, stat.st_size)
    for stat in (os.stat(Path(__file__).resolve().parent / f"{name}.py") for name in KERNEL_MODULES)
)


def _key_on_every_kernel_module(dispatcher: CPUDispatcher) -> None:
    """Make ``dispatcher``'s on-disk cache stale when any of :data:`KERNEL_MODULES` changes, not only its own file
    (numba compares the stamp its index was saved with to this one). A numba whose internals differ keeps its own
    stamp."""
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    if cache_file is not None and hasattr(cache_file, "_source_stamp"):
        cache_file._source_stamp = _KERNEL_SOURCES_STAMP  # noqa: SLF001


class Refused(Exception):  # noqa: N818 - not an error: the caller takes its general path
    """Raised by a call of a :class:`Kernel` with ``accepts`` whose arguments it does not accept."""


class Kernel(CPUDispatcher):
    """numba's CPU dispatcher whose calls without compiled code go through :data:`FIRST_CALLS`.

    numba calls ``_compile_for_args`` when no compiled version matches the argument types, and calls what it
    returns with the arguments: compiled code, or (here) the kernel's uncompiled twin. A kernel given
    ``accepts`` (:func:`kernel`) raises :class:`Refused` there instead for arguments that predicate refuses:
    such a kernel is compiled for one set of argument types only, and numba's own C-level match of the types
    is its gate on a warm call, at no cost.
    """

    accepts: Callable[[tuple[Any, ...]], bool] | None = None

    def _compile_for_args(self, *args: Any, **kws: Any) -> Any:
        if self.accepts is not None and not self.accepts(args):
            raise Refused(self.py_func.__qualname__)
        return FIRST_CALLS.route(self, args, kws)

    def _compile_now(self, args: tuple[Any, ...], kws: dict[str, Any]) -> Any:
        return super()._compile_for_args(*args, **kws)  # type: ignore[misc]


def kernel(
    function: F | None = None, *, inline: bool = False, accepts: Callable[[tuple[Any, ...]], bool] | None = None
) -> Any:
    """Compile ``function`` with numba (``@kernel`` or ``@kernel(inline=True)`` for small helpers).

    Options: cached on disk (no recompilation per process), the GIL released (threads can run kernels
    side by side), and NumPy's error model: float division follows IEEE (the kernels guard every
    divisor), which spares a zero check per division in the inner loops (about a tenth of the time
    of a shooting line). The first call without compiled code runs as :class:`Kernel` says.

    ``accepts``: for a kernel compiled for one set of argument types only (a public entry point's fast path),
    the predicate on a call's arguments saying whether they have those types; a call whose types have no
    compiled code and that it refuses raises :class:`Refused` rather than compiling another version.
    """

    def decorate(python_function: F) -> Kernel:
        options = {
            "nopython": True,
            "boundscheck": None,
            "nogil": True,
            "error_model": "numpy",
            "inline": "always" if inline else "never",
        }
        dispatcher = Kernel(py_func=python_function, locals={}, targetoptions=options)
        dispatcher.enable_caching()
        _key_on_every_kernel_module(dispatcher)
        dispatcher.accepts = accepts
        _KERNELS[dispatcher] = inline
        return dispatcher

    return decorate if function is None else decorate(function)


# --------------------------------------------------------------------------- the twins


def _libm(function: Callable[[float], float]) -> Callable[[Any], float]:
    """``function`` of :mod:`math` as numba compiles the NumPy function of that name on a float: the C
    library's, NaN (not an error) for a non-finite argument."""

    def scalar(x: Any) -> float:
        return function(x) if math.isfinite(x) else math.nan

    return scalar


def _numpy_as_compiled() -> types.SimpleNamespace:
    """``numpy`` as the twins see it: the same module, but the transcendental functions of a float are the C
    library's, which is what numba compiles them to; NumPy's own loops may use SIMD approximations that
    differ in the last bit, and a last bit can move an anti-aliased pixel."""
    namespace = types.SimpleNamespace(**vars(np))
    namespace.cos, namespace.sin = _libm(math.cos), _libm(math.sin)
    namespace.arctan2 = math.atan2
    return namespace


_TWINS: dict[Kernel, Callable[..., Any]] = {}
_TWINS_LOCK = threading.Lock()


def twin(dispatcher: Kernel) -> Callable[..., Any]:
    """The uncompiled twin of ``dispatcher``: its Python function, calling the twins of the kernels it calls.

    Built for every kernel at once, on first need (again when kernels were defined since): each kernel
    module's globals copied, each kernel in them replaced by its twin (``types.FunctionType(code,
    twin_globals, ...)``), ``np`` by :func:`_numpy_as_compiled`. No dispatcher is called, so nothing compiles.
    """
    with _TWINS_LOCK:
        if dispatcher not in _TWINS:
            _TWINS.clear()
            numpy_twin = _numpy_as_compiled()
            module_globals: dict[str, dict[str, Any]] = {}
            functions: dict[Kernel, Callable[..., Any]] = {}
            for k in _KERNELS:
                f = k.py_func
                twin_globals = module_globals.setdefault(f.__module__, {})
                functions[k] = types.FunctionType(f.__code__, twin_globals, f.__name__, f.__defaults__, f.__closure__)
                functions[k].__doc__ = f.__doc__
            for module_name, twin_globals in module_globals.items():
                twin_globals.update(vars(sys.modules[module_name]))
                for name, value in twin_globals.items():
                    if isinstance(value, Kernel):
                        twin_globals[name] = functions[value]
                    elif value is np:
                        twin_globals[name] = numpy_twin
            _TWINS.update(functions)
    return _TWINS[dispatcher]


def _twin_argument(value: Any) -> Any:
    """An argument as the twin reads it: a default numba left out is filled in; structured arrays, which
    numba reads by field name (``record.step_m``), are viewed as :class:`numpy.recarray`, which NumPy does."""
    if isinstance(value, OmittedArg):
        return value.value
    if isinstance(value, np.ndarray) and value.dtype.names is not None:
        return value.view(np.recarray)
    if isinstance(value, np.void) and value.dtype.names is not None:
        return np.array(value).view(np.recarray)[()]
    return value


def _call_twin(dispatcher: Kernel) -> Callable[..., Any]:
    function = twin(dispatcher)

    def call(*args: Any) -> Any:
        with np.errstate(all="ignore"):  # IEEE results without warnings, as the compiled kernels give them
            return function(*map(_twin_argument, args))

    return call


# --------------------------------------------------------------------------- the cache and the lock


def _signature_cached(dispatcher: Kernel, args: tuple[Any, ...]) -> bool:
    """Whether numba's on-disk cache holds ``dispatcher`` compiled for the types of ``args``.

    Reads numba's cache index, as its own loader does (its key: argument types, the CPU, the bytecode).
    A numba whose internals differ reads as cached: then numba decides, as it would without aimbot.
    """
    try:
        argtypes = tuple(
            numba.types.Omitted(a.value) if isinstance(a, OmittedArg) else dispatcher.typeof_pyval(a) for a in args
        )
        cache = dispatcher._cache  # type: ignore[attr-defined]  # noqa: SLF001
        key = cache._index_key(argtypes, dispatcher.targetctx.codegen())  # type: ignore[attr-defined]  # noqa: SLF001
        return key in cache._cache_file._load_index()  # noqa: SLF001
    except Exception:  # noqa: BLE001 - an unexpected numba: let it compile or load as it does
        return True


def compiled_on_disk(*dispatchers: Any) -> bool:
    """Whether each kernel has compiled code, in this process or in numba's on-disk cache (any signature).

    Reads numba's cache index of each dispatcher (microseconds; the index is keyed on the timestamps of
    :data:`KERNEL_MODULES`, so a kernel reads as not compiled after an edit of any of them). A dispatcher without
    a cache, or a numba whose internals differ, counts as compiled: the check only decides whether to print a
    notice.
    """
    for dispatcher in dispatchers:
        if getattr(dispatcher, "overloads", None):
            continue
        load_index = getattr(getattr(getattr(dispatcher, "_cache", None), "_cache_file", None), "_load_index", None)
        try:
            if load_index is not None and not load_index():
                return False
        except Exception:  # noqa: BLE001 - a damaged or foreign index: numba recompiles, the notice is optional
            continue
    return True


def cold() -> bool:
    """Whether some kernel called from Python (not inlined) has no compiled code yet: a cue call would compile
    it, or draw with the twins while it compiles."""
    return not compiled_on_disk(*(k for k, inline in _KERNELS.items() if not inline))


class _MachineLock:
    """The file lock that keeps compilation to one process per machine (``fcntl.flock`` on :data:`LOCK_PATH`;
    where there is none, every process compiles for itself)."""

    def __init__(self) -> None:
        try:
            import fcntl
        except ImportError:  # not POSIX
            self.fcntl = None
        else:
            self.fcntl = fcntl

    def try_acquire(self) -> int | None:
        """An open descriptor holding the lock, or None when another process holds it (or there is no lock)."""
        if self.fcntl is None:
            return None
        fd = os.open(LOCK_PATH, os.O_RDWR | os.O_CREAT, 0o600)
        try:
            self.fcntl.flock(fd, self.fcntl.LOCK_EX | self.fcntl.LOCK_NB)
        except OSError:
            os.close(fd)
            return None
        return fd

    def acquire(self) -> int | None:
        """A descriptor holding the lock, waiting for it while another process compiles."""
        if self.fcntl is None:
            return None
        fd = os.open(LOCK_PATH, os.O_RDWR | os.O_CREAT, 0o600)
        self.fcntl.flock(fd, self.fcntl.LOCK_EX)
        return fd

    @staticmethod
    def release(fd: int | None) -> None:
        if fd is not None:
            os.close(fd)  # closing the last descriptor of the open file releases the lock


MACHINE_LOCK = _MachineLock()


# --------------------------------------------------------------------------- the policy


def _mode() -> str:
    mode = os.environ.get(MODE_VARIABLE, "auto")
    if mode not in MODES:
        print(
            f"aimbot: {MODE_VARIABLE}={mode!r} is not one of {', '.join(MODES)}; using 'compiled'",
            file=sys.stderr,
            flush=True,
        )
        return "compiled"
    return mode


class FirstCalls:
    """What a kernel call without compiled code runs (see the module's docstring); one per process, thread-safe.

    Attributes:
        mode: ``auto``, ``compiled`` or ``python`` (:data:`MODE_VARIABLE`).
        stream: where notices go (default: stderr at the time of printing).
    """

    def __init__(self, mode: str) -> None:
        self.mode = mode
        self.stream: TextIO | None = None
        self._lock = threading.Lock()
        self._drawing_with_twins = False  # a background compile runs (ours or another process's)
        self._spawned = False  # this process started one
        self._next_poll = 0.0
        self._printed: set[str] = set()
        self._compiling = threading.local()  # set while aimbot.warmup() compiles in this thread

    def notice(self, text: str) -> bool:
        """Print ``text`` once per process; whether it was printed now."""
        with self._lock:
            if text in self._printed:
                return False
            self._printed.add(text)
        print(text, file=self.stream or sys.stderr, flush=True)
        return True

    def route(self, dispatcher: Kernel, args: tuple[Any, ...], kws: dict[str, Any]) -> Any:
        """The callable numba runs for a call of ``dispatcher`` with ``args`` it has no compiled code for."""
        if self.mode == "python":
            return _call_twin(dispatcher)
        if self.mode == "compiled" or getattr(self._compiling, "active", False):
            return self._compile(dispatcher, args, kws)
        with self._lock:
            if self._drawing_with_twins and not self._background_done():
                return _call_twin(dispatcher)
            if _signature_cached(dispatcher, args):
                run_twin = False
            else:
                run_twin = self._start_background()
        if run_twin:
            self.notice(BACKGROUND_NOTICE.format(seconds=COMPILE_SECONDS))
            return _call_twin(dispatcher)
        return self._compile(dispatcher, args, kws)

    def _compile(self, dispatcher: Kernel, args: tuple[Any, ...], kws: dict[str, Any]) -> Any:
        """Load the kernel from numba's cache, or compile it here (saying so once first)."""
        if not _signature_cached(dispatcher, args):
            self.notice(COMPILE_NOTICE.format(seconds=COMPILE_SECONDS))
        return dispatcher._compile_now(args, kws)  # noqa: SLF001

    def _background_done(self) -> bool:
        """Whether the background compile has ended (checked every :data:`POLL_S` at most; lock held)."""
        now = time.monotonic()
        if now < self._next_poll:
            return False
        self._next_poll = now + POLL_S
        fd = MACHINE_LOCK.try_acquire()
        if fd is None:
            return False
        MACHINE_LOCK.release(fd)
        self._drawing_with_twins = False
        return True

    def _start_background(self) -> bool:
        """Make sure a background compile runs; whether to draw with the twins meanwhile (lock held).

        Another process's compile (the machine lock is taken): wait for it with the twins. Else start one,
        handing it the lock, unless this process already did (its compile ended without this kernel: then
        the caller compiles it itself).
        """
        if MACHINE_LOCK.fcntl is None or self._spawned or not sys.executable:
            return False
        fd = MACHINE_LOCK.try_acquire()
        if fd is not None:
            try:
                _spawn_background_compile(fd)
            except OSError:
                return False
            finally:
                MACHINE_LOCK.release(fd)  # the child's inherited descriptor keeps the lock until it exits
            self._spawned = True
        self._drawing_with_twins = True
        self._next_poll = time.monotonic() + POLL_S
        return True

    def compiling(self) -> _Compiling:
        """A context in which this thread's kernel calls compile (or load) instead of running twins."""
        return _Compiling(self._compiling)

    def after_fork(self) -> None:
        self._lock = threading.Lock()


class _Compiling:
    def __init__(self, flag: threading.local) -> None:
        self.flag = flag

    def __enter__(self) -> None:
        self.previous = getattr(self.flag, "active", False)
        self.flag.active = True

    def __exit__(self, *exc: object) -> None:
        self.flag.active = self.previous


FIRST_CALLS = FirstCalls(_mode())
if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=FIRST_CALLS.after_fork)  # a lock held by another thread at fork time


def _spawn_background_compile(lock_fd: int) -> None:
    """Start ``python -m aimbot.warm`` detached, holding the machine lock through an inherited ``lock_fd``;
    it compiles every kernel into numba's on-disk cache (its output is dropped: the notice was printed here)."""
    package_root = str(Path(__file__).resolve().parents[1])
    path = os.pathsep.join(p for p in (package_root, os.environ.get("PYTHONPATH")) if p)
    subprocess.Popen(  # noqa: S603 - this interpreter, a fixed module
        [sys.executable, "-m", "aimbot.warm", "--holding-lock"],
        env={**os.environ, MODE_VARIABLE: "compiled", "PYTHONPATH": path},
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        pass_fds=(lock_fd,),
        start_new_session=True,  # outlives a short command (aimbot render), so its next run is compiled
    )


def announce_compilation(stream: TextIO | None = None) -> bool:
    """Print, once per process, the notice the first cue call would print (:data:`BACKGROUND_NOTICE` or
    :data:`COMPILE_NOTICE`) when some kernel has no compiled code: for commands that show progress, so
    the notice comes before their progress bar.

    Returns:
        Whether the notice was printed now.
    """
    if FIRST_CALLS.mode == "python" or not cold():
        return False
    if stream is not None:
        FIRST_CALLS.stream = stream
    background = FIRST_CALLS.mode == "auto" and MACHINE_LOCK.fcntl is not None
    return FIRST_CALLS.notice((BACKGROUND_NOTICE if background else COMPILE_NOTICE).format(seconds=COMPILE_SECONDS))


@kernel(inline=True)
def all_finite(values: Any) -> bool:
    """Whether every entry of the array ``values`` is finite (no NaN, no infinity).

    A loop rather than ``np.all(np.isfinite(values))``, which allocates a temporary array per call.
    """
    for value in values.flat:
        if not np.isfinite(value):
            return False
    return True


def per_item(
    kernel_function: Callable[..., None], items: np.ndarray, item_ndim: int, out_item: tuple[int, ...], *args: Any
) -> np.ndarray:
    """Run ``kernel_function(*args, items, out)`` on ``items`` flattened to ``(N, *item)`` and a new ``out``
    ``(N, *out_item)``; returns ``out`` shaped like ``items`` (leading axes kept), flagged read-only.

    For the derived attributes (a camera's projection, an end-effector's rotation) computed on first access.
    """
    split = items.ndim - item_ndim  # leading axes before it, one item's axes after
    out = np.empty(items.shape[:split] + out_item)
    kernel_function(*args, items.reshape((-1, *items.shape[split:])), out.reshape((-1, *out_item)))
    out.setflags(write=False)
    return out
