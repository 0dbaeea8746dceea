"""openpi's wire format: msgpack with NumPy arrays, as ``openpi_client.msgpack_numpy`` encodes them.

An array travels as the map ``{b"__ndarray__": True, b"data": <bytes>, b"dtype": <dtype.str>,
b"shape": <list>}``, a NumPy scalar as ``{b"__npgeneric__": True, b"data": <item>, b"dtype": <str>}``.
Object, void and complex arrays are refused (openpi refuses them too, to never fall back to pickle).
Needs ``msgpack`` (extra ``robot``), imported when first used.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from aimbot.errors import fail


def _encode(obj: Any) -> Any:
    if isinstance(obj, np.ndarray | np.generic) and obj.dtype.kind in ("V", "O", "c"):
        raise fail(
            "observation",
            f"holds an array of dtype {obj.dtype}",
            "send numeric or bool arrays (openpi's msgpack-numpy refuses object/void/complex)",
        )
    if isinstance(obj, np.ndarray):
        array = np.ascontiguousarray(obj)
        return {
            b"__ndarray__": True,
            b"data": array.tobytes(),
            b"dtype": array.dtype.str,
            b"shape": array.shape,
        }
    if isinstance(obj, np.generic):
        return {b"__npgeneric__": True, b"data": obj.item(), b"dtype": obj.dtype.str}
    return obj


def _decode(obj: dict) -> Any:
    if b"__ndarray__" in obj:
        return np.ndarray(buffer=obj[b"data"], dtype=np.dtype(obj[b"dtype"]), shape=tuple(obj[b"shape"]))
    if b"__npgeneric__" in obj:
        return np.dtype(obj[b"dtype"]).type(obj[b"data"])
    return obj


def packb(obj: Any) -> bytes:
    """Encode ``obj`` (nested dicts/lists of numbers, strings, bytes and NumPy arrays) to msgpack bytes."""
    import msgpack

    return msgpack.packb(obj, default=_encode)


def unpackb(data: bytes) -> Any:
    """Decode msgpack bytes written by :func:`packb` or by ``openpi_client.msgpack_numpy``.

    Arrays come back read-only, backed by the message buffer (copy them to modify).
    """
    import msgpack

    return msgpack.unpackb(data, object_hook=_decode)
