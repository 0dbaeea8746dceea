"""Engines: local inline, local processes (spawn) and Ray run the same function per task."""

from __future__ import annotations

import os
import socket
import time

import pytest

from aimbot.datasets.engines import EngineError, RayOptions, engine_session, run_tasks
from aimbot.errors import InputError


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


def test_closing_the_iterator_cancels_the_remaining_tasks() -> None:
    outcomes = run_tasks(square_or_fail, list(range(50)), engine="local", workers=2)
    first = next(outcomes)
    outcomes.close()  # type: ignore[attr-defined]
    assert first.error is None


def test_bad_engine_arguments_name_the_argument() -> None:
    with pytest.raises(InputError, match="engine"):
        run_tasks(square_or_fail, [1], engine="spark")
    with pytest.raises(InputError, match="workers"):
        run_tasks(square_or_fail, [1], workers=0)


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
