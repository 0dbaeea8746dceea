"""Execution engines for per-episode dataset work: local processes or Ray tasks.

Both engines run the same module-level function on each task and yield an :class:`Outcome` per
task as soon as it finishes (in completion order, not submission order). A task's exception is
returned in its outcome instead of being raised, so the caller decides whether to stop; closing the
iterator early (``close()`` or leaving a ``for`` loop) cancels the tasks that have not started (local
processes let the running ones finish; Ray interrupts them). Per-episode writes are atomic, so an
interrupted task leaves no half-written episode.

- ``"local"``: ``workers == 1`` runs the tasks in this process, one after the other (no pickling,
  easiest to debug); ``workers > 1`` uses a :class:`concurrent.futures.ProcessPoolExecutor` with the
  ``spawn`` start method (safe with threads, numba and MuJoCo contexts in the parent: a forked child
  would inherit locks held by the parent's threads, such as PyAV's, and hang on them). Functions and
  tasks must be picklable. Workers die with the process that started them, ``kill -9`` included
  (see :func:`_die_with_parent`).
- ``"ray"``: each task is a Ray task (``ray.remote(fn)``, one CPU each, no retries). With
  ``ray_address=None`` a local Ray instance is started with ``workers`` CPUs and shut down at the
  end; with an address (``"auto"``, ``"ray://host:10001"``) the job joins that cluster, whose nodes
  must have ``aimbot`` installed.
"""

from __future__ import annotations

import os
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, Literal

EngineName = Literal["local", "ray"]
ENGINES: tuple[str, ...] = ("local", "ray")


@dataclass(frozen=True)
class Outcome:
    """What one task produced.

    Attributes:
        task: the task object as submitted.
        result: the function's return value (None when it raised).
        error: the exception it raised, or None.
        traceback: the formatted traceback of ``error`` ("" when it succeeded).
    """

    task: Any
    result: Any = None
    error: BaseException | None = None
    traceback: str = ""


def run_tasks(
    fn: Callable[[Any], Any],
    tasks: Iterable[Any],
    *,
    engine: str = "local",
    workers: int = 1,
    ray_address: str | None = None,
) -> Iterator[Outcome]:
    """Run ``fn(task)`` for every task on ``engine``; yield an :class:`Outcome` per finished task.

    Args:
        fn: a module-level (picklable) function of one argument.
        tasks: picklable task objects.
        engine: ``"local"`` (processes) or ``"ray"``.
        workers: number of worker processes (local) or CPUs of the local Ray instance (>= 1).
        ray_address: Ray cluster address; None starts a local instance (``engine="ray"`` only).

    Returns:
        An iterator of outcomes in completion order; close it to cancel the remaining tasks.
    """
    check_engine_arguments(engine, workers, ray_address)
    task_list = list(tasks)
    if engine == "ray":
        return _run_ray(fn, task_list, workers, ray_address)
    if workers == 1:
        return _run_inline(fn, task_list)
    return _run_processes(fn, task_list, workers)


def check_engine_arguments(engine: str, workers: int, ray_address: str | None = None) -> None:
    """Check the arguments of :func:`run_tasks` before a job does any work.

    Raises:
        aimbot.InputError: naming ``engine``, ``workers`` or ``ray_address`` (an unknown engine, a
            worker count that is not a positive integer, an address without ``engine="ray"``, or
            ``engine="ray"`` without Ray installed).
    """
    import importlib.util
    import numbers

    from aimbot.errors import fail

    if engine not in ENGINES:
        raise fail("engine", f"unknown engine {engine!r}", f"use one of {', '.join(ENGINES)}")
    if isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or workers < 1:
        raise fail("workers", f"must be an integer >= 1, got {workers!r}", "pass a positive number of workers")
    if ray_address is not None and engine != "ray":
        raise fail(
            "ray_address", f"is {ray_address!r} but the engine is {engine!r}", "add engine 'ray' or drop the address"
        )
    if engine == "ray" and importlib.util.find_spec("ray") is None:
        raise fail(
            "engine", "'ray' needs Ray, which is not installed", "pip install 'aimbot[ray]' or use engine 'local'"
        )


def _call(fn: Callable[[Any], Any], task: Any) -> Outcome:
    try:
        return Outcome(task, result=fn(task))
    except Exception as error:  # noqa: BLE001 - returned to the caller, who decides
        return Outcome(task, error=error, traceback=traceback.format_exc())


def _run_inline(fn: Callable[[Any], Any], tasks: list[Any]) -> Iterator[Outcome]:
    for task in tasks:
        yield _call(fn, task)


def _run_processes(fn: Callable[[Any], Any], tasks: list[Any], workers: int) -> Iterator[Outcome]:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait

    # Workers start in this thread (submit spawns them), so the kernel's parent-death signal, which
    # follows the thread that started a process, is only safe to use from the main thread.
    in_main_thread = threading.current_thread() is threading.main_thread()
    pool = ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_die_with_parent,
        initargs=(os.getpid(), in_main_thread),
    )
    futures: dict[Future[Outcome], Any] = {pool.submit(_call, fn, task): task for task in tasks}
    pending = set(futures)
    try:
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                error = future.exception()
                if error is None:
                    yield future.result()
                else:  # the worker process died (killed, out of memory) or pickling failed
                    yield Outcome(futures[future], error=_explain_pool_error(error), traceback=repr(error))
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


#: Seconds between a worker's checks that the process that started it is still alive.
PARENT_POLL_S = 0.25


def _die_with_parent(parent_pid: int, use_kernel_signal: bool) -> None:
    """Worker initializer: end this worker as soon as the process that started it dies.

    A parent killed with ``kill -9`` never tells its pool to stop, and the pool's task queue stays
    open in the sibling workers, so without this the workers finish their tasks and wait forever.
    On Linux the kernel sends this worker SIGKILL when its parent dies (``PR_SET_PDEATHSIG``; only
    when the pool was started from the parent's main thread, since the signal follows the thread
    that started the worker, not the process). Everywhere, a daemon thread checks every
    :data:`PARENT_POLL_S` seconds that the parent pid is unchanged (an orphan is re-parented).
    """
    if use_kernel_signal and sys.platform.startswith("linux"):
        _set_parent_death_signal()
    if os.getppid() != parent_pid:  # the parent died before the signal was armed
        os._exit(1)

    def watch() -> None:
        while True:
            if os.getppid() != parent_pid:
                os._exit(1)
            time.sleep(PARENT_POLL_S)

    threading.Thread(target=watch, name="aimbot-parent-watchdog", daemon=True).start()


def _set_parent_death_signal() -> None:
    """Ask Linux to SIGKILL this process when its parent dies (``prctl(PR_SET_PDEATHSIG, SIGKILL)``)."""
    import ctypes
    import signal

    pr_set_pdeathsig = 1
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(pr_set_pdeathsig, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):
        pass  # the watchdog thread still ends this worker


def _explain_pool_error(error: BaseException) -> BaseException:
    """Add the usual cause to a dead worker pool's error (spawned workers re-import ``__main__``)."""
    from concurrent.futures.process import BrokenProcessPool

    if isinstance(error, BrokenProcessPool):
        return BrokenProcessPool(
            f"{error} A worker process died: out of memory, killed, or the calling script lacks an "
            "`if __name__ == '__main__':` guard (workers > 1 start with 'spawn' and re-import the script)"
        )
    return error


def _ray_runtime_env() -> dict[str, Any]:
    """Make a local Ray instance's workers import this copy of aimbot (also when not pip-installed)."""
    import aimbot

    package_parent = os.path.dirname(os.path.dirname(os.path.abspath(aimbot.__file__)))
    paths = [package_parent, *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    return {"env_vars": {"PYTHONPATH": os.pathsep.join(dict.fromkeys(paths))}}


def _run_ray(fn: Callable[[Any], Any], tasks: list[Any], workers: int, ray_address: str | None) -> Iterator[Outcome]:
    try:
        import ray
    except ImportError as error:
        raise ImportError("engine='ray' needs Ray: pip install 'aimbot[ray]'") from error

    started_here = False
    if not ray.is_initialized():
        if ray_address is None:
            ray.init(
                num_cpus=workers,
                include_dashboard=False,
                log_to_driver=False,
                configure_logging=False,
                runtime_env=_ray_runtime_env(),
            )
        else:
            ray.init(address=ray_address, log_to_driver=False, configure_logging=False)
        started_here = True
    remote = ray.remote(num_cpus=1, max_retries=0)(_call)
    refs = {remote.remote(fn, task): task for task in tasks}
    pending = list(refs)
    try:
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for ref in done:
                try:
                    yield ray.get(ref)
                except Exception as error:  # noqa: BLE001 - the worker died (RayTaskError, WorkerCrashedError)
                    cause = getattr(error, "cause", None)
                    yield Outcome(refs[ref], error=cause or error, traceback=str(error))
    finally:
        for ref in pending:
            ray.cancel(ref)
        if pending:
            ray.wait(pending, num_returns=len(pending), timeout=60)
        if started_here:
            ray.shutdown()


def progress_bar(total: int, enabled: bool, desc: str) -> Any:
    """A tqdm bar over ``total`` episodes (unit "ep", with rate and ETA); silent when not ``enabled``.

    Use it as a context manager; ``set_postfix_str`` adds e.g. frames/s.
    """
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="ep", dynamic_ncols=True, disable=not enabled)
