"""One job per output: a lock file created with ``O_CREAT | O_EXCL``, which is atomic on local disks
and on the shared file systems clusters use (NFSv3+, Lustre, GPFS, CephFS), unlike ``flock``.

The file holds who took it (host, pid, start time, a random token, the command line) and the holder
touches it every :data:`HEARTBEAT_S` seconds. A lock is stale, and taken over, when its holder
ran on this host and its pid is gone, or when it has not been touched for :data:`STALE_AFTER_S`
seconds (a holder on another host that died). Otherwise :func:`output_lock` raises
:class:`OutputLockedError` naming the holder and the lock file.
"""

from __future__ import annotations

import contextlib
import json
import os
import socket
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from aimbot.datasets.episode import DatasetError

#: Seconds between the holder's touches of its lock file.
HEARTBEAT_S = 10.0
#: A lock not touched for this long is stale (its holder died on another host); allows for clock skew.
STALE_AFTER_S = 120.0


class OutputLockedError(DatasetError):
    """Another job holds the output's lock; the message names its host, pid, start time and the file."""


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _read(path: Path) -> dict[str, Any] | None:
    try:
        return dict(json.loads(path.read_text()))
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return {}  # being written right now, or garbage: judged by its age alone


def stale_reason(path: Path, holder: dict[str, Any], now: float | None = None) -> str | None:
    """Why the lock at ``path`` held by ``holder`` is stale, or None while it is live."""
    try:
        age = (time.time() if now is None else now) - path.stat().st_mtime
    except FileNotFoundError:
        return "it is gone"
    if holder.get("host") == socket.gethostname() and isinstance(holder.get("pid"), int):
        if not _pid_alive(holder["pid"]):
            return f"its process {holder['pid']} on this host is gone"
        return None
    if age > STALE_AFTER_S:
        return f"it was last touched {age:.0f} s ago (> {STALE_AFTER_S:.0f} s)"
    return None


def _describe(path: Path, holder: dict[str, Any]) -> str:
    started = holder.get("started")
    when = time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime(started)) if isinstance(started, int | float) else "?"
    return (
        f"host {holder.get('host', '?')}, pid {holder.get('pid', '?')}, started {when}"
        + (f", command {holder['command']!r}" if holder.get("command") else "")
        + f"; lock file {path}"
    )


def _take_over(path: Path, holder: dict[str, Any]) -> None:
    """Move a stale lock aside, unless another job took it over meanwhile (then put that one back)."""
    aside = path.with_name(f"{path.name}.stale-{uuid.uuid4().hex[:8]}")
    try:
        os.rename(path, aside)
    except FileNotFoundError:
        return
    if (_read(aside) or {}).get("token") != holder.get("token"):
        with contextlib.suppress(OSError):
            os.link(aside, path)  # fails if yet another job holds it now; then that one wins
    aside.unlink(missing_ok=True)


def acquire(path: Path) -> str:
    """Create the lock file at ``path``; return the token that proves it is ours.

    Raises:
        OutputLockedError: a live job holds it.
    """
    path.parent.mkdir(parents=True, exist_ok=True)
    token = uuid.uuid4().hex
    record = {"host": socket.gethostname(), "pid": os.getpid(), "started": time.time(), "token": token,
              "command": " ".join(sys.argv)}  # fmt: skip
    for _ in range(5):
        try:
            fd = os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            holder = _read(path)
            if holder is None:
                continue  # released between our open and read
            reason = stale_reason(path, holder)
            if reason is None:
                raise OutputLockedError(
                    f"{path.parent}: another job is writing this output ({_describe(path, holder)}); wait for "
                    "it to finish, or delete the lock file if that job is dead"
                ) from None
            print(f"aimbot: taking over a stale lock ({reason}): {_describe(path, holder)}", file=sys.stderr)
            _take_over(path, holder)
            continue
        with os.fdopen(fd, "w") as f:
            json.dump(record, f)
        return token
    raise OutputLockedError(f"{path}: could not take the lock (other jobs keep taking it); try again")


def release(path: Path, token: str) -> None:
    """Delete the lock file if it is still ours."""
    if (_read(path) or {}).get("token") == token:
        path.unlink(missing_ok=True)


@contextlib.contextmanager
def output_lock(path: str | os.PathLike[str] | None) -> Iterator[None]:
    """Hold the lock file ``path`` for the block (None: no lock), touching it every :data:`HEARTBEAT_S`.

    Raises:
        OutputLockedError: a live job holds it (named in the message).
    """
    if path is None:
        yield
        return
    lock = Path(path)
    token = acquire(lock)
    stop = threading.Event()

    def heartbeat() -> None:
        while not stop.wait(HEARTBEAT_S):
            with contextlib.suppress(OSError):
                os.utime(lock)

    thread = threading.Thread(target=heartbeat, name="aimbot-lock-heartbeat", daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop.set()
        thread.join()
        release(lock, token)
