"""A real Ray cluster on loopback for tests and benchmarks: a head started by ``ray start --head --block``
on 127.0.0.1 and, with ``nodes=2`` or more, further raylets on 127.0.0.1 joined to it.

Everything stays on 127.0.0.1: ``RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER=0`` keeps ``ray start`` from
rewriting ``--node-ip-address=127.0.0.1`` to the machine's outward address (and :meth:`check_loopback`
checks every socket of every node's processes). The same setting makes ``ray start --address``
refuse a second node ("Multi-node Ray clusters are not supported"), and allowing it (``=1``) moves
the node onto the outward address, so the other nodes are started by ``ray_node.py`` in a child
process each: ``ray._private.node.Node(head=False)`` with ``RayParams`` for 127.0.0.1, which is what
``ray start --address --block`` runs past its refusal, and what ``ray.cluster_utils.Cluster.add_node``
(the DeveloperAPI Ray's own test suite uses for several nodes on one machine) runs, with its settings.
No Ray code is patched. ``Cluster`` itself was not used: it starts its head inside the calling
process, not with ``ray start --head`` (what a user runs, and what the tests should join), cannot add
a node to a head it did not start, and writes the machine-wide ``/tmp/ray/ray_current_cluster`` that
``ray.init("auto")`` of every other Ray user on the machine reads. ``Node`` is not public API, so a
Ray upgrade may change it; the cluster then fails to start with Ray's error (nothing is skipped).

Token authentication (Ray's default) uses a token made for this cluster only
(``RAY_AUTH_TOKEN_PATH``; ``~/.ray/auth_token`` is neither read nor written). The cluster has its own
temp dir and ports. Each node's starting command leads a process group of its own (its raylet and
agents stay in it; Ray's workers lead their own, below their raylet): :meth:`stop` and
:meth:`kill_node` collect the node's processes, frozen so that no worker starts meanwhile, and end
exactly those, nothing else on the machine (``ray stop`` would stop every Ray on the machine). A
killed node is marked dead in about 6 s (GCS health checks every second, dead after 3 misses; with
Ray's defaults, 5 misses 3 s apart, it took 15 s on this machine).
"""

from __future__ import annotations

import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

LOOPBACK = "127.0.0.1"
NODE_SCRIPT = Path(__file__).with_name("ray_node.py")
#: What ``ray_node.py`` prints once its node has registered with the head.
READY = "READY"
#: GCS health checks of the nodes: a killed node is marked dead after 3 failed checks 1 s apart (a check
#: of a live node fails only after its timeout, Ray's default 10 s, so a loaded machine does not lose nodes).
HEALTH_CHECKS = {"RAY_health_check_period_ms": "1000", "RAY_health_check_failure_threshold": "3"}


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind((LOOPBACK, 0))
        return int(s.getsockname()[1])


def _answers(port: int) -> bool:
    try:
        socket.create_connection((LOOPBACK, port), timeout=1).close()
    except OSError:
        return False
    return True


class _Node:
    """One node's processes: the command that started it (``ray start --head --block`` or ``ray_node.py``)
    and the raylet, agents and workers below it."""

    def __init__(self, command: list[str], env: dict[str, str], log: Path) -> None:
        self.log = log
        with log.open("wb") as out:
            self.process = subprocess.Popen(command, env=env, stdout=out, stderr=subprocess.STDOUT,
                                            start_new_session=True)  # fmt: skip

    def processes(self) -> list[psutil.Process]:
        """The starting command and all its descendants; none once :meth:`end` has reaped it."""
        if self.process.returncode is not None:  # its pid may name another process by now
            return []
        try:
            root = psutil.Process(self.process.pid)
            return [root, *root.children(recursive=True)]
        except psutil.NoSuchProcess:
            return []

    @property
    def node_id(self) -> str:
        """Ray's id of this node (hex), from its raylet's command line; "" before the raylet runs."""
        for process in self.processes():
            try:
                for argument in process.cmdline():
                    if argument.startswith("--node_id="):
                        return argument.split("=", 1)[1]
            except psutil.NoSuchProcess:
                continue
        return ""

    def exited(self) -> bool:
        """Whether the starting command has exited (it is not reaped: its pid still names its group)."""
        return os.waitid(os.P_PID, self.process.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None

    def end(self, graceful_s: float) -> None:
        """SIGTERM the starting command (it stops the node's processes) and give it ``graceful_s``
        seconds (0: none, as when a machine is lost); then freeze what is left (SIGSTOP to the node's
        process group: no raylet starts a worker meanwhile), collect it and SIGKILL it; reap."""
        if self.process.returncode is not None:
            return
        group = self.process.pid  # names this node's process group, and no other, until the command is reaped
        remaining = {process.pid: process for process in self.processes()}  # before any orphan leaves the tree
        if graceful_s > 0:
            os.kill(group, signal.SIGTERM)  # not Popen.send_signal: that may reap the command
            deadline = time.monotonic() + graceful_s
            while not self.exited() and time.monotonic() < deadline:
                time.sleep(0.1)
        for sig in (signal.SIGSTOP, signal.SIGKILL):
            try:
                os.killpg(group, sig)
            except ProcessLookupError:  # nothing of the group is left
                break
            if sig == signal.SIGSTOP:  # workers lead groups of their own: they are found below their raylet
                remaining.update({process.pid: process for process in self.processes()})
        for process in remaining.values():
            try:
                process.kill()
            except psutil.NoSuchProcess:
                pass
        psutil.wait_procs([p for p in remaining.values() if p.pid != group], timeout=10)
        self.process.wait()


class LoopbackCluster:
    """A Ray cluster of ``nodes`` nodes on 127.0.0.1 with ``num_cpus`` CPUs each; use as a context manager.

    ``LoopbackCluster(num_cpus=2)`` is one node with 2 CPUs; ``LoopbackCluster(num_cpus=1, nodes=2)`` a
    head and a second raylet with 1 CPU each, so 2 tasks of 1 CPU run one on each node.

    Attributes:
        address: the GCS address (``127.0.0.1:PORT``) for ``--ray-address`` / ``RAY_ADDRESS``.
        dashboard: the job-submission address (``http://127.0.0.1:PORT``), on the head.
        env: the environment for drivers and ``ray`` commands joining it (loopback, its token).
        nodes: the running nodes, the head first (:meth:`kill_node` removes one, :meth:`add_node` adds one).
    """

    def __init__(self, num_cpus: int = 2, env: dict[str, str] | None = None, nodes: int = 1) -> None:
        if nodes < 1:
            raise ValueError(f"a cluster has at least its head node, got nodes={nodes}")
        # Short: Ray's unix socket paths live under it (108-byte limit).
        self.folder = Path(tempfile.mkdtemp(prefix="abray-", dir="/tmp"))
        token = self.folder / "token"
        token.write_text(secrets.token_hex(32))
        self.env = {**os.environ, **(env or {}), "RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0",
                    "RAY_AUTH_TOKEN_PATH": str(token), "RAY_USAGE_STATS_ENABLED": "0", **HEALTH_CHECKS}  # fmt: skip
        self.env.pop("RAY_ADDRESS", None)
        self.port, self.dashboard_port = free_port(), free_port()
        self.address = f"{LOOPBACK}:{self.port}"
        self.dashboard = f"http://{LOOPBACK}:{self.dashboard_port}"
        self.num_cpus = num_cpus
        self.node_count = nodes
        self.nodes: list[_Node] = []
        self._logs = 0

    def ray(self) -> str:
        """The ``ray`` command of this Python environment."""
        return str(Path(sys.executable).with_name("ray"))

    def start(self, timeout_s: float = 120.0) -> LoopbackCluster:
        """Start the head, wait until its GCS and job server answer, then start the other nodes."""
        command = [
            self.ray(), "start", "--head", "--block", f"--node-ip-address={LOOPBACK}", f"--port={self.port}",
            f"--num-cpus={self.num_cpus}", f"--dashboard-host={LOOPBACK}", f"--dashboard-port={self.dashboard_port}",
            f"--temp-dir={self.folder / 't'}", "--disable-usage-stats",
            # Ray's fixed defaults (agent 52365, client server 10001) would meet any other Ray on the machine
            # (another test run, a stale cluster): its job agent then never registers, and a submission fails with
            # "No available agent to submit job".
            f"--dashboard-agent-listen-port={free_port()}", f"--ray-client-server-port={free_port()}",
        ]  # fmt: skip
        head = self._start_node(command)
        deadline = time.monotonic() + timeout_s
        while not (_answers(self.port) and _answers(self.dashboard_port) and self._job_server_ready()):
            self._check_starting(head, deadline, "the loopback Ray head")
            time.sleep(1)
        while len(self.nodes) < self.node_count:
            self.add_node(timeout_s)
        return self

    def add_node(self, timeout_s: float = 120.0) -> None:
        """Start one more raylet on 127.0.0.1 with ``num_cpus`` CPUs (``ray_node.py``) and wait until
        it has registered with the head."""
        node = self._start_node([sys.executable, str(NODE_SCRIPT), self.address, str(self.num_cpus),
                                 str(self.folder / "t")])  # fmt: skip
        deadline = time.monotonic() + timeout_s
        while READY not in node.log.read_text(errors="replace"):
            self._check_starting(node, deadline, f"loopback Ray node {len(self.nodes) - 1}")
            time.sleep(0.5)

    def _start_node(self, command: list[str]) -> _Node:
        self._logs += 1
        node = _Node(command, self.env, self.folder / f"node{self._logs}.log")
        self.nodes.append(node)
        return node

    def _check_starting(self, node: _Node, deadline: float, what: str) -> None:
        if node.exited() or time.monotonic() > deadline:
            text = node.log.read_text(errors="replace")[-3000:]
            self.stop()
            raise RuntimeError(f"{what} did not start:\n{text}")

    def _job_server_ready(self) -> bool:
        import urllib.error
        import urllib.request

        try:
            with urllib.request.urlopen(f"{self.dashboard}/api/version", timeout=2):
                return True
        except urllib.error.HTTPError:  # e.g. 401 without the token: the server is up
            return True
        except OSError:
            return False

    def kill_node(self, index: int) -> None:
        """SIGKILL every process of node ``index`` (1 or later; 0 is the head) at once, as when its
        machine is lost: the starting command, raylet, agents and workers. The node leaves
        :attr:`nodes`; the head marks it dead a few seconds later (:data:`HEALTH_CHECKS`)."""
        if index == 0:
            raise ValueError("node 0 is the head: the cluster ends with it; kill node 1 or later")
        self.nodes.pop(index).end(graceful_s=0)

    def processes(self) -> list[psutil.Process]:
        """Every process of every node: ``ray start`` and its GCS, raylet, workers and agents; the other
        nodes' ``ray_node.py`` and their raylets, workers and agents."""
        return [process for node in self.nodes for process in node.processes()]

    def check_loopback(self) -> list[str]:
        """Sockets of the cluster's processes bound to or talking to anything but 127.0.0.1."""
        outside = []
        for process in self.processes():
            try:
                connections = process.net_connections(kind="inet")
            except (psutil.NoSuchProcess, psutil.AccessDenied):
                continue
            for c in connections:
                for address in (c.laddr, c.raddr):
                    if address and address.ip not in (LOOPBACK, "::ffff:127.0.0.1"):
                        outside.append(f"pid {process.pid} {process.name()}: {c.laddr} -> {c.raddr} ({c.status})")
        return outside

    def stop(self) -> None:
        """Stop every process of this cluster (and only those), the head last; remove its folder."""
        while self.nodes:
            self.nodes.pop().end(graceful_s=60)
        shutil.rmtree(self.folder, ignore_errors=True)

    def __enter__(self) -> LoopbackCluster:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
