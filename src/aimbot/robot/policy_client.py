"""Websocket policy clients speaking openpi's protocol (see :mod:`aimbot.robot.policy_server`)."""

from __future__ import annotations

from contextlib import ExitStack
from typing import Any

from aimbot.robot.wire import packb, unpackb


class WebsocketPolicyClient:
    """A minimal client for an openpi policy server, for when ``openpi-client`` is not installed.

    Same protocol and interface as ``openpi_client.websocket_client_policy.WebsocketClientPolicy``:
    the constructor connects and reads the server's metadata; :meth:`infer` sends one observation and
    returns the action dict.

    Args:
        host: ``"ws://host:port"`` or a host name (then ``port`` is appended).
        port: TCP port.
        api_key: sent as ``Authorization: Api-Key <key>`` when given.
        open_timeout_s: how long to wait for the connection.
    """

    def __init__(
        self,
        host: str = "127.0.0.1",
        port: int | None = None,
        api_key: str | None = None,
        open_timeout_s: float = 10.0,
    ) -> None:
        from websockets.sync.client import connect

        self._stack = ExitStack()
        uri = host if host.startswith("ws") else f"ws://{host}"
        if port is not None:
            uri += f":{port}"
        headers = {"Authorization": f"Api-Key {api_key}"} if api_key else None
        self._ws = self._stack.enter_context(
            connect(uri, compression=None, max_size=None, additional_headers=headers, open_timeout=open_timeout_s)
        )
        greeting = self._ws.recv()
        if isinstance(greeting, str):
            raise RuntimeError(f"Policy server at {uri} sent text instead of its metadata:\n{greeting}")
        self._metadata = unpackb(greeting)

    def get_server_metadata(self) -> dict:
        """The metadata the server sent on connect."""
        return self._metadata

    def infer(self, obs: dict) -> dict:
        """Send ``obs`` and return the server's action dict.

        Raises:
            RuntimeError: the server answered with an error (its traceback is in the message).
        """
        self._ws.send(packb(obs))
        response = self._ws.recv()
        if isinstance(response, str):
            raise RuntimeError(f"Error in inference server:\n{response}")
        return unpackb(response)

    def reset(self) -> None:
        """Nothing to reset on the client side (kept for openpi's policy interface)."""

    def close(self) -> None:
        """Close the connection."""
        self._stack.close()

    def __enter__(self) -> WebsocketPolicyClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def connect_policy(host: str = "127.0.0.1", port: int | None = None, api_key: str | None = None) -> Any:
    """Connect to an openpi policy server: ``openpi_client``'s ``WebsocketClientPolicy`` when installed
    (extra ``openpi``), else :class:`WebsocketPolicyClient` (same protocol)."""
    try:
        from openpi_client.websocket_client_policy import WebsocketClientPolicy
    except ImportError:
        return WebsocketPolicyClient(host, port, api_key)
    return WebsocketClientPolicy(host, port, api_key)
