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
- ``"ray"``: each task is a Ray task named by its task (``name``), with the CPUs, memory and custom
  resources of :class:`RayOptions`, at most ``max_in_flight`` submitted at a time, and retried by Ray
  when its worker or node dies (``max_retries``; a task's own exception is never retried). Without
  an address (and no ``$RAY_ADDRESS``) a local Ray instance is started with ``workers`` CPUs and shut
  down at the end; with one (``"auto"``, ``"host:6379"``, ``"ray://host:10001"``) the job joins that
  cluster after checking within ``connect_timeout_s`` that it answers. Paths in tasks must be
  absolute and on a file system every node shares (workers run in the raylet's working directory).
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass, field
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
        lost: the task did not fail by itself: its worker process or node died (after the engine's
            retries) or the engine cancelled it; running it again may well succeed.
    """

    task: Any
    result: Any = None
    error: BaseException | None = None
    traceback: str = ""
    lost: bool = False


def run_tasks(
    fn: Callable[[Any], Any],
    tasks: Iterable[Any],
    *,
    engine: str = "local",
    workers: int | None = 1,
    ray_address: str | None = None,
    ray: RayOptions | None = None,
    name: Callable[[Any], str] | None = None,
) -> Iterator[Outcome]:
    """Run ``fn(task)`` for every task on ``engine``; yield an :class:`Outcome` per finished task.

    Args:
        fn: a module-level (picklable) function of one argument.
        tasks: picklable task objects.
        engine: ``"local"`` (processes) or ``"ray"``.
        workers: number of worker processes (local) or CPUs of the local Ray instance (>= 1);
            on a joined Ray cluster the number of tasks in flight (None: as many as its CPUs take).
        ray_address: Ray cluster address (shorthand for ``RayOptions(address=...)``).
        ray: the Ray settings (:class:`RayOptions`; ``engine="ray"`` only).
        name: a task's name for Ray (shown in ``ray list tasks``, the dashboard, the worker's
            process title); default the function's name.

    Returns:
        An iterator of outcomes in completion order; close it to cancel the remaining tasks.
    """
    check_engine_arguments(engine, workers, ray_address)
    task_list = list(tasks)
    if engine == "ray":
        options = ray if ray is not None else RayOptions(address=ray_address)
        return _run_ray(fn, task_list, workers, options, name or (lambda _: fn.__name__))
    if workers is None or workers == 1:
        return _run_inline(fn, task_list)
    return _run_processes(fn, task_list, workers)


def check_engine_arguments(engine: str, workers: int | None, ray_address: str | None = None) -> None:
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
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or workers < 1):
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


def _new_pool(workers: int) -> Any:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    # Workers start in this thread (submit spawns them), so the kernel's parent-death signal, which
    # follows the thread that started a process, is only safe to use from the main thread.
    in_main_thread = threading.current_thread() is threading.main_thread()
    return ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_die_with_parent,
        initargs=(os.getpid(), in_main_thread),
    )


class _SessionPool:
    """The worker processes an :func:`engine_session` keeps for all its :func:`run_tasks` calls (a job's
    episodes, then its verification), started at the first call; a pool a worker death broke is replaced."""

    def __init__(self, workers: int) -> None:
        self.workers = workers
        self.pool: Any = None

    def get(self) -> Any:
        if self.pool is None:
            self.pool = _new_pool(self.workers)
        return self.pool

    def discard(self) -> None:
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
        self.pool = None


_SESSION = threading.local()  # .pools: the open sessions' pools of this thread, innermost last


def _session_pool(workers: int) -> _SessionPool | None:
    return next((p for p in reversed(getattr(_SESSION, "pools", [])) if p.workers == workers), None)


def _run_processes(fn: Callable[[Any], Any], tasks: list[Any], workers: int) -> Iterator[Outcome]:
    from concurrent.futures import FIRST_COMPLETED, Future, wait

    session = _session_pool(workers)
    pool = session.get() if session is not None else _new_pool(workers)
    futures: dict[Future[Outcome], Any] = {pool.submit(_call, fn, task): task for task in tasks}
    pending = set(futures)
    broken = False
    try:
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                error = future.exception()
                if error is None:
                    yield future.result()
                else:  # the worker process died (killed, out of memory) or pickling failed
                    broken = True
                    yield Outcome(futures[future], error=_explain_pool_error(error), traceback=repr(error), lost=True)
    finally:
        if session is None:
            pool.shutdown(wait=True, cancel_futures=True)
        elif broken:
            session.discard()
        else:  # the session's pool stays: cancel what has not started, wait for what runs
            for future in pending:
                future.cancel()
            wait(pending)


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


class EngineError(RuntimeError):
    """The engine failed, not the input: no Ray cluster at the address, a lost connection, a task no
    node can run. The message says what to check."""


@dataclass(frozen=True)
class RayOptions:
    """How tasks run on Ray (``engine="ray"``).

    Attributes:
        address: the cluster to join (``"auto"``, ``"host:6379"``, ``"ray://host:10001"``); None:
            ``$RAY_ADDRESS`` when set (as in every ``ray job submit``), else a local instance with
            ``workers`` CPUs, shut down at the end.
        num_cpus: CPUs each task reserves (fractions allowed).
        memory_mb: memory each task reserves in MiB (None: none; Ray then does not limit placement by memory).
        resources: custom resources each task needs, e.g. ``{"ssd": 1}`` (nodes started with
            ``ray start --resources``).
        max_in_flight: tasks submitted at a time (backpressure); None: ``workers`` when joining
            with an explicit ``workers``, else the cluster's CPUs divided by ``num_cpus``.
        max_retries: how often Ray reruns a task lost to the infrastructure (its worker process or
            node died); episode writes are idempotent, so a rerun is safe. Input errors are never retried.
        runtime_env: the Ray ``runtime_env`` of the job's workers; None: ``PYTHONPATH`` naming this
            copy of aimbot (nodes see it on the shared file system) and the driver's ``AIMBOT_*``
            variables. Pass e.g. ``{"py_modules": [...], "pip": [...]}`` for nodes without a shared file system.
        connect_timeout_s: seconds to wait for the cluster's address to answer before failing.
    """

    address: str | None = None
    num_cpus: float = 1.0
    memory_mb: float | None = None
    resources: Mapping[str, float] = field(default_factory=dict)
    max_in_flight: int | None = None
    max_retries: int = 3
    runtime_env: Mapping[str, Any] | None = None
    connect_timeout_s: float = 10.0

    def __post_init__(self) -> None:
        from aimbot.errors import fail

        if not self.num_cpus >= 0:
            raise fail("ray num_cpus", f"must be >= 0, got {self.num_cpus}", "pass CPUs per task, e.g. 1")
        if self.memory_mb is not None and not self.memory_mb > 0:
            raise fail("ray memory_mb", f"must be > 0, got {self.memory_mb}", "pass MiB per task or leave it unset")
        if self.max_in_flight is not None and self.max_in_flight < 1:
            raise fail("ray max_in_flight", f"must be >= 1, got {self.max_in_flight}", "pass a positive number")
        if self.max_retries < 0:
            raise fail("ray max_retries", f"must be >= 0, got {self.max_retries}", "pass 0 for no retries")
        if not self.connect_timeout_s > 0:
            raise fail("ray connect_timeout_s", f"must be > 0, got {self.connect_timeout_s}", "pass seconds")

    def resolved_address(self) -> str | None:
        """The address to join: ``address``, else ``$RAY_ADDRESS``, else None (a local instance)."""
        return self.address or os.environ.get("RAY_ADDRESS") or None


def _ray_runtime_env() -> dict[str, Any]:
    """Workers import this copy of aimbot (also when not pip-installed; on a cluster through the shared
    file system) and see the driver's ``AIMBOT_*`` settings."""
    import aimbot

    package_parent = os.path.dirname(os.path.dirname(os.path.abspath(aimbot.__file__)))
    paths = [package_parent, *filter(None, os.environ.get("PYTHONPATH", "").split(os.pathsep))]
    env = {"PYTHONPATH": os.pathsep.join(dict.fromkeys(paths))}
    env.update({k: v for k, v in os.environ.items() if k.startswith("AIMBOT_")})
    submitted = json.loads(os.environ.get("RAY_JOB_CONFIG_JSON_ENV_VAR") or "{}").get("runtime_env") or {}
    # Inside `ray job submit` the job's own runtime_env is merged with this one; Ray refuses overlaps.
    for name in submitted.get("env_vars") or {}:
        env.pop(name, None)
    return {"env_vars": env} if env else {}


def _probe(address: str, timeout_s: float) -> None:
    """Fail in ``timeout_s`` with a clear message when nothing answers at the cluster's address
    (``ray.init`` itself retries for minutes)."""
    import socket

    target = address.split("://", 1)[1] if "://" in address else address
    if target in ("auto", "local") or address.startswith("auto"):
        try:
            from ray._private.services import canonicalize_bootstrap_address

            target = canonicalize_bootstrap_address(target) or ""
        except Exception as error:  # noqa: BLE001 - Ray's lookup of the running cluster failed
            raise EngineError(
                f"Ray address {address!r}: no running Ray cluster found on this machine ({error}); "
                "start one with `ray start --head` or pass --ray-address host:port"
            ) from error
        if not target:
            return
    host, _, port = target.rstrip("/").rpartition(":")
    if not host or not port.isdigit():
        raise EngineError(f"Ray address {address!r} is not host:port (or auto, ray://host:port)")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=timeout_s).close()
    except OSError as error:
        raise EngineError(
            f"Ray cluster at {address!r} does not answer ({error}, waited up to {timeout_s:g} s); check that "
            "`ray start --head` runs there and that the address and port are right"
        ) from error


@contextlib.contextmanager
def ray_session(options: RayOptions, workers: int | None = None) -> Iterator[bool]:
    """Connect to Ray for the duration of the block; yield whether this call connected (and will
    disconnect). Joins ``options.resolved_address()`` (after checking in seconds that it answers)
    or starts a local instance with ``workers`` CPUs. An already initialised Ray is used as it is.

    Raises:
        EngineError: no cluster answers at the address, or ``ray.init`` failed (message says why).
        ImportError: Ray is not installed.
    """
    try:
        import ray
    except ImportError as error:
        raise ImportError("engine='ray' needs Ray: pip install 'aimbot[ray]'") from error

    if ray.is_initialized():
        yield False
        return
    address = options.resolved_address()
    runtime_env = dict(options.runtime_env) if options.runtime_env is not None else _ray_runtime_env()
    common: dict[str, Any] = {"configure_logging": False, "log_to_driver": True, "runtime_env": runtime_env}
    try:
        if address is None:
            ray.init(num_cpus=workers or 1, include_dashboard=False, **common)
        else:
            _probe(address, options.connect_timeout_s)
            ray.init(address=address, **common)
    except EngineError:
        raise
    except Exception as error:  # noqa: BLE001 - Ray raises ConnectionError, RuntimeError, AuthenticationError, ...
        where = f"the Ray cluster at {address!r}" if address else "a local Ray instance"
        raise EngineError(f"cannot connect to {where}: {type(error).__name__}: {error}") from error
    try:
        yield True
    finally:
        ray.shutdown()


@contextlib.contextmanager
def engine_session(engine: str, workers: int | None, ray: RayOptions | None = None) -> Iterator[None]:
    """Hold the engine for the block: for ``"ray"`` connect (or start a local instance) now, so that a
    wrong address fails in seconds before anything is written; for ``"local"`` with ``workers > 1``
    keep one pool of worker processes for every :func:`run_tasks` call of the block in this thread
    (started at the first call, stopped at the end), so later phases of a job do not start processes again."""
    if engine != "ray":
        if workers is None or workers == 1:
            yield
            return
        session = _SessionPool(workers)
        pools = _SESSION.__dict__.setdefault("pools", [])
        pools.append(session)
        try:
            yield
        finally:
            pools.remove(session)
            session.discard()
        return
    with ray_session(ray if ray is not None else RayOptions(), workers):
        yield


def _per_task_request(options: RayOptions) -> dict[str, float]:
    request = {"CPU": float(options.num_cpus), **{k: float(v) for k, v in options.resources.items()}}
    if options.memory_mb is not None:
        request["memory"] = float(options.memory_mb) * 2**20
    return {k: v for k, v in request.items() if v > 0}


def _check_feasible(request: Mapping[str, float]) -> None:
    """Fail now, not hang, when no node of the cluster has the resources one task asks for."""
    import ray

    nodes = [n.get("Resources", {}) for n in ray.nodes() if n.get("Alive")]
    if nodes and not any(all(node.get(k, 0.0) >= v for k, v in request.items()) for node in nodes):
        biggest = [{k: node.get(k, 0.0) for k in request} for node in nodes]
        raise EngineError(
            f"no node of the Ray cluster can run a task needing {dict(request)} (nodes have {biggest}); "
            "lower --ray-cpus/--ray-memory-mb or start nodes with those resources"
        )


def _in_flight_cap(options: RayOptions, workers: int | None, started_here: bool) -> int:
    import ray

    if options.max_in_flight is not None:
        return options.max_in_flight
    if workers is not None or started_here:
        return max(1, workers or 1)
    cpus = float(ray.cluster_resources().get("CPU", 1.0))
    return max(1, int(cpus // options.num_cpus) if options.num_cpus > 0 else int(cpus))


def parallelism(engine: str, workers: int | None, ray: RayOptions | None = None) -> int:
    """How many tasks :func:`run_tasks` runs at once with these arguments (for splitting work into
    tasks): ``workers`` locally; on Ray the tasks in flight (``max_in_flight``, else ``workers``,
    else the cluster's CPUs over ``num_cpus``; needs a connected Ray, e.g. inside :func:`engine_session`)."""
    if engine != "ray":
        return max(1, workers or 1)
    return _in_flight_cap(ray if ray is not None else RayOptions(), workers, started_here=False)


WORKER_LOGS_HINT = (
    "the worker's output is printed above (log_to_driver); more in `ray logs` or <ray session dir>/logs on its node"
)


def _run_ray(
    fn: Callable[[Any], Any],
    tasks: list[Any],
    workers: int | None,
    options: RayOptions,
    name: Callable[[Any], str],
) -> Iterator[Outcome]:
    import ray
    from ray.exceptions import RayError, RayTaskError

    with ray_session(options, workers) as started_here:
        request = _per_task_request(options)
        _check_feasible(request)
        remote = ray.remote(_call)
        # _call returns the task's own errors, so Ray retries only tasks whose worker or node died.
        task_options: dict[str, Any] = {"num_cpus": options.num_cpus, "max_retries": options.max_retries,
                                        "retry_exceptions": False}  # fmt: skip
        if "memory" in request:
            task_options["memory"] = int(request["memory"])  # bytes
        if options.resources:
            task_options["resources"] = dict(options.resources)
        cap = _in_flight_cap(options, workers, started_here)
        waiting = list(reversed(tasks))
        refs: dict[Any, Any] = {}
        try:
            while waiting or refs:
                while waiting and len(refs) < cap:
                    task = waiting.pop()
                    refs[remote.options(name=name(task), **task_options).remote(fn, task)] = task
                try:
                    done, _ = ray.wait(list(refs), num_returns=1)
                except RayError as error:
                    raise EngineError(f"the Ray cluster was lost mid-job: {type(error).__name__}: {error}") from error
                for ref in done:
                    task = refs.pop(ref)
                    try:
                        yield ray.get(ref)
                    except RayTaskError as error:  # raised on the worker outside the function: loading the task
                        cause = getattr(error, "cause", None) or error
                        message = (
                            f"Ray task {name(task)!r} could not run on its worker: {type(cause).__name__}: {cause}; "
                            "check that every node can import aimbot and its dependencies (the shared file system, "
                            f"or --ray-runtime-env) and read the paths; {WORKER_LOGS_HINT}"
                        )
                        yield Outcome(task, error=cause, traceback=message, lost=True)
                    except RayError as error:  # the worker or node died (after the retries), or was cancelled
                        cause = getattr(error, "cause", None) or error
                        message = (
                            f"Ray task {name(task)!r} was lost to an infrastructure failure after "
                            f"{options.max_retries} retries: {type(error).__name__}: {error}; {WORKER_LOGS_HINT}"
                        )
                        yield Outcome(task, error=cause, traceback=message, lost=True)
        finally:
            for ref in refs:
                ray.cancel(ref)
            if refs:
                ray.wait(list(refs), num_returns=len(refs), timeout=60)


def progress_bar(total: int, enabled: bool, desc: str) -> Any:
    """A tqdm bar over ``total`` episodes (unit "ep", with rate and ETA); silent when not ``enabled``.

    Use it as a context manager; ``set_postfix_str`` adds e.g. frames/s.
    """
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="ep", dynamic_ncols=True, disable=not enabled)
