"""A local policy server speaking openpi's websocket protocol, for tests and offline dry runs.

The protocol (``openpi.serving.websocket_policy_server``): on connect the server sends one msgpack
message of metadata; then each binary message from the client is a msgpack-packed observation dict and
the server answers with a msgpack-packed action dict; if the policy raises, the server sends the
traceback as a text message and closes the connection. Encoding: :mod:`aimbot.robot.wire`.

The server binds to loopback only, serves at most ``max_requests`` observations in total and is stopped
by :meth:`FakePolicyServer.stop` (or the ``with`` block), so a test can never leave it running.
"""

from __future__ import annotations

import threading
import traceback
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from aimbot.errors import fail
from aimbot.robot.wire import packb, unpackb

PolicyFn = Callable[[dict], dict]


def zero_actions(horizon: int = 10, action_dim: int = 8) -> PolicyFn:
    """A policy function answering every observation with ``{"actions": zeros (horizon, action_dim)}``."""

    def policy(obs: dict) -> dict:
        return {"actions": np.zeros((horizon, action_dim), dtype=np.float32)}

    return policy


class FakePolicyServer:
    """Serve ``policy(obs) -> dict`` over openpi's websocket protocol on ``ws://127.0.0.1:<port>``.

    Args:
        policy: called with each decoded observation; returns the action dict to send back.
        metadata: sent to each client on connect (openpi sends e.g. the action shape).
        port: TCP port on 127.0.0.1; 0 picks a free one (see :attr:`port`).
        max_requests: the server answers at most this many observations, then closes connections.
        keep_observations: how many received observations :attr:`observations` keeps (latest last).

    Use as a context manager, or call :meth:`start` and :meth:`stop`.
    """

    def __init__(
        self,
        policy: PolicyFn | None = None,
        *,
        metadata: Mapping[str, Any] | None = None,
        port: int = 0,
        max_requests: int = 1000,
        keep_observations: int = 16,
    ) -> None:
        if max_requests < 1:
            raise fail("max_requests", f"is {max_requests}", "pass a positive bound on observations served")
        self.policy = policy if policy is not None else zero_actions()
        self.metadata = dict(metadata or {})
        self.max_requests = max_requests
        self.keep_observations = keep_observations
        self.observations: list[dict] = []
        self.requests = 0
        self._requested_port = port
        self._server: Any = None
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self._connections: set[Any] = set()

    @property
    def port(self) -> int:
        """The bound TCP port (after :meth:`start`)."""
        if self._server is None:
            raise fail("server", "is not started", "call start() or use it in a with block")
        return int(self._server.socket.getsockname()[1])

    @property
    def uri(self) -> str:
        """``ws://127.0.0.1:<port>``."""
        return f"ws://127.0.0.1:{self.port}"

    def _handle(self, connection: Any) -> None:
        with self._lock:
            self._connections.add(connection)
        try:
            self._serve_connection(connection)
        finally:
            with self._lock:
                self._connections.discard(connection)

    def _serve_connection(self, connection: Any) -> None:
        import websockets

        connection.send(packb(self.metadata))
        while True:
            try:
                message = connection.recv()
            except websockets.ConnectionClosed:
                return
            with self._lock:
                if self.requests >= self.max_requests:
                    connection.close()
                    return
                self.requests += 1
            try:
                obs = unpackb(message)
                with self._lock:
                    self.observations.append(obs)
                    del self.observations[: -self.keep_observations]
                action = self.policy(obs)
                connection.send(packb(action))
            except websockets.ConnectionClosed:
                return
            except Exception:
                connection.send(traceback.format_exc())
                connection.close(code=1011, reason="Internal server error. Traceback included in previous frame.")
                return

    def start(self) -> FakePolicyServer:
        """Bind to 127.0.0.1 and serve in a background thread; returns ``self``."""
        from websockets.sync.server import serve

        if self._server is not None:
            return self
        self._server = serve(self._handle, "127.0.0.1", self._requested_port, compression=None, max_size=None)
        self._thread = threading.Thread(target=self._server.serve_forever, name="aimbot-fake-policy", daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop serving, close connections and join the thread."""
        if self._server is None:
            return
        self._server.shutdown()
        with self._lock:
            connections = list(self._connections)
        for connection in connections:
            connection.close()
        if self._thread is not None:
            self._thread.join(timeout_s)
        self._server = None
        self._thread = None

    def __enter__(self) -> FakePolicyServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
