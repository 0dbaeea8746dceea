"""One job per output: the O_EXCL lock file names its holder, and a dead holder's lock is taken over."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from aimbot.datasets import lock as lock_module
from aimbot.datasets.lock import OutputLockedError, output_lock


def test_a_second_holder_is_refused_with_the_first_named(tmp_path: Path) -> None:
    path = tmp_path / "meta" / ".aimbot_job.lock"
    with output_lock(path):
        holder = json.loads(path.read_text())
        assert holder["host"] == socket.gethostname() and holder["pid"] == os.getpid()
        with pytest.raises(OutputLockedError, match=rf"another job.*pid {os.getpid()}.*lock file {path}"):
            with output_lock(path):
                pass
        assert path.is_file()  # the refused job did not remove it
    assert not path.exists()  # released


def test_the_lock_of_a_dead_process_on_this_host_is_taken_over(tmp_path: Path, capsys) -> None:
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    path = tmp_path / ".out.hdf5.aimbot_job.lock"
    path.write_text(json.dumps({"host": socket.gethostname(), "pid": int(dead.stdout), "started": 0, "token": "x"}))
    with output_lock(path):
        assert json.loads(path.read_text())["pid"] == os.getpid()
    assert f"its process {int(dead.stdout)} on this host is gone" in capsys.readouterr().err


def test_a_lock_from_another_host_is_stale_only_when_not_touched(tmp_path: Path) -> None:
    path = tmp_path / ".lock"
    path.write_text(json.dumps({"host": "node-7", "pid": 1, "started": time.time(), "token": "x"}))
    with pytest.raises(OutputLockedError, match="host node-7, pid 1"):
        with output_lock(path):
            pass
    old = time.time() - lock_module.STALE_AFTER_S - 5
    os.utime(path, (old, old))  # its holder stopped touching it: died with its node
    with output_lock(path):
        assert json.loads(path.read_text())["host"] == socket.gethostname()


def test_the_holder_touches_its_lock(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setattr(lock_module, "HEARTBEAT_S", 0.05)
    path = tmp_path / ".lock"
    with output_lock(path):
        old = time.time() - 1000
        os.utime(path, (old, old))
        time.sleep(0.5)
        assert time.time() - path.stat().st_mtime < 100
