"""Engines: local inline, local processes (spawn) and Ray run the same function per task; worker
processes neither inherit the caller's held locks nor outlive a killed caller."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest

from aimbot.datasets.engines import EngineError, RayOptions, engine_session, run_tasks
from aimbot.errors import InputError

from .conftest import check_kill_9_ends, killed_at_exit, running


def _load_only_in(pid: int) -> int:
    if os.getpid() != pid:
        raise ModuleNotFoundError("No module named 'aimbot_only_on_the_driver'")
    return 0


class LoadsOnlyInThisProcess:
    """A task that unpickles only in the process that made it, as a task whose module the worker
    nodes cannot import."""

    def __reduce__(self) -> tuple[object, tuple[int]]:
        return _load_only_in, (os.getpid(),)


def square_or_fail(x: int) -> tuple[int, int]:
    """Module-level (picklable) task: (x*x, worker pid); fails on negative input."""
    if x < 0:
        raise ValueError(f"negative input {x}")
    return x * x, os.getpid()


@pytest.mark.parametrize("workers", [1, 2])
def test_local_engine_runs_every_task_and_returns_errors(workers: int) -> None:
    outcomes = list(run_tasks(square_or_fail, [3, -1, 4, 5], engine="local", workers=workers))
    assert sorted(o.task for o in outcomes) == [-1, 3, 4, 5]
    by_task = {o.task: o for o in outcomes}
    assert {t: by_task[t].result[0] for t in (3, 4, 5)} == {3: 9, 4: 16, 5: 25}
    failed = by_task[-1]
    assert isinstance(failed.error, ValueError) and "negative input -1" in str(failed.error)
    assert "negative input" in failed.traceback and failed.result is None
    pids = {by_task[t].result[1] for t in (3, 4, 5)}
    if workers == 1:
        assert pids == {os.getpid()}  # inline
    else:
        assert os.getpid() not in pids  # spawned worker processes


def test_an_engine_session_keeps_its_worker_processes_for_every_phase() -> None:
    import psutil

    me = psutil.Process()
    with engine_session("local", 2):
        first = {o.result[1] for o in run_tasks(square_or_fail, [1, 2, 3, 4], engine="local", workers=2)}
        workers = {child.pid for child in me.children() if child.is_running()}
        second = {o.result[1] for o in run_tasks(square_or_fail, [5, 6, 7], engine="local", workers=2)}
        failing = list(run_tasks(square_or_fail, [-1, 8], engine="local", workers=2))  # a task's error keeps the pool
        third = {o.result[1] for o in failing if o.error is None}
    assert first <= workers and second <= workers and third <= workers  # the same processes, not new ones
    assert os.getpid() not in first | second
    assert not [child for child in me.children() if child.pid in first | second | third]  # stopped at the end


def test_closing_the_iterator_cancels_the_remaining_tasks() -> None:
    outcomes = run_tasks(square_or_fail, list(range(50)), engine="local", workers=2)
    first = next(outcomes)
    outcomes.close()  # type: ignore[attr-defined]
    assert first.error is None


def test_bad_engine_arguments_name_the_argument() -> None:
    with pytest.raises(InputError, match="engine"):
        run_tasks(square_or_fail, [1], engine="spark")
    for workers in (0, -2, 1.5, True):
        with pytest.raises(InputError, match=r"^workers: .*; pass a positive number"):
            run_tasks(square_or_fail, [1], workers=workers)  # type: ignore[arg-type]
    with pytest.raises(InputError, match=r"^ray_address: .*engine"):
        run_tasks(square_or_fail, [1], ray_address="auto")


#: Held by a thread of the test's process while workers run, as PyAV's threads hold their locks.
_HELD_BY_A_THREAD = threading.Lock()


def take_the_held_lock(_task: int) -> bool:
    """Whether this worker can take :data:`_HELD_BY_A_THREAD` (a forked worker inherits it locked)."""
    acquired = _HELD_BY_A_THREAD.acquire(timeout=5)
    if acquired:
        _HELD_BY_A_THREAD.release()
    return acquired


def test_workers_do_not_inherit_locks_held_by_the_callers_threads() -> None:
    """The hang of issue 9: a pool forked while another thread held a lock (PyAV's frame cleanup)
    deadlocked in the children; workers must start from a fresh interpreter."""
    holding, release = threading.Event(), threading.Event()

    def hold() -> None:
        with _HELD_BY_A_THREAD:
            holding.set()
            release.wait()

    holder = threading.Thread(target=hold)
    holder.start()
    holding.wait()
    try:
        outcomes = list(run_tasks(take_the_held_lock, [0, 1], engine="local", workers=2))
    finally:
        release.set()
        holder.join()
    assert [o.error for o in outcomes] == [None, None]
    assert [o.result for o in outcomes] == [True, True]


_KILLED_PARENT = """
import os, sys, threading, time
from aimbot.datasets.engines import run_tasks

def nap(path):
    with open(path + ".tmp", "w") as f:
        f.write(str(os.getpid()))
    os.replace(path + ".tmp", path)
    time.sleep(120)

def run():
    for _ in run_tasks(nap, [os.path.join(sys.argv[1], f"worker{i}") for i in range(2)], workers=2):
        pass

if __name__ == "__main__":
    if sys.argv[2] == "main":
        run()
    else:  # no parent-death signal from another thread: the workers' watchdog must do it
        thread = threading.Thread(target=run)
        thread.start()
        thread.join()
"""


@pytest.mark.parametrize("pool_thread", ["main", "other"])
def test_workers_die_when_their_parent_is_killed(tmp_path: Path, pool_thread: str) -> None:
    script = tmp_path / "parent.py"
    script.write_text(textwrap.dedent(_KILLED_PARENT))
    import aimbot

    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(Path(aimbot.__file__).parents[1]),
                                                        os.environ.get("PYTHONPATH", "")]))  # fmt: skip
    parent = subprocess.Popen([sys.executable, str(script), str(tmp_path), pool_thread], env=env,
                              start_new_session=True, text=True)  # fmt: skip
    with killed_at_exit(parent):
        files = [tmp_path / f"worker{i}" for i in range(2)]
        deadline = time.monotonic() + 120
        while not all(f.exists() for f in files):
            assert parent.poll() is None, "the parent ended early"
            assert time.monotonic() < deadline, "the workers never started"
            time.sleep(0.05)
        workers = [int(f.read_text()) for f in files]
        assert all(running(pid) for pid in workers)
        check_kill_9_ends(parent, workers)


def test_ray_engine_on_a_local_instance(monkeypatch) -> None:
    ray = pytest.importorskip("ray", reason="Ray is needed for engine='ray' (pip install aimbot[ray])")
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")  # the local instance binds 127.0.0.1 only
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    with engine_session("ray", 2):
        outcomes = list(run_tasks(square_or_fail, [2, -3, 6], engine="ray", workers=2, name=lambda x: f"sq[{x}]"))
        by_task = {o.task: o for o in outcomes}
        assert by_task[2].result[0] == 4 and by_task[6].result[0] == 36
        assert os.getpid() not in {by_task[2].result[1], by_task[6].result[1]}  # ran in Ray workers
        assert "negative input -3" in str(by_task[-3].error) and not by_task[-3].lost  # an input error
        assert ray.util.get_node_ip_address() == "127.0.0.1"
        # A task its worker cannot load: an engine failure (not an input error) that says what to check.
        (unloadable,) = run_tasks(square_or_fail, [LoadsOnlyInThisProcess()], engine="ray", workers=2)
        assert unloadable.lost and "aimbot_only_on_the_driver" in str(unloadable.error)
        assert "could not run on its worker" in unloadable.traceback and "--ray-runtime-env" in unloadable.traceback
        # A task no node can run fails at once instead of waiting forever.
        with pytest.raises(EngineError, match=r"no node of the Ray cluster can run a task needing.*'ssd'"):
            list(run_tasks(square_or_fail, [1], engine="ray", ray=RayOptions(resources={"ssd": 1})))
    assert not ray.is_initialized()  # the local instance it started is shut down again


def test_ray_address_comes_from_the_environment_and_an_unreachable_one_fails_fast(monkeypatch) -> None:
    pytest.importorskip("ray", reason="Ray is needed for engine='ray' (pip install aimbot[ray])")
    monkeypatch.setenv("RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER", "0")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # nobody listens there once closed
    monkeypatch.setenv("RAY_ADDRESS", f"127.0.0.1:{port}")
    assert RayOptions().resolved_address() == f"127.0.0.1:{port}"  # as `ray job submit` sets it
    assert RayOptions(address="auto").resolved_address() == "auto"
    start = time.monotonic()
    with pytest.raises(EngineError, match=rf"Ray cluster at '127.0.0.1:{port}' does not answer"):
        with engine_session("ray", None, RayOptions(connect_timeout_s=1)):
            pass
    assert time.monotonic() - start < 30
    with pytest.raises(InputError, match="ray max_retries"):
        RayOptions(max_retries=-1)
