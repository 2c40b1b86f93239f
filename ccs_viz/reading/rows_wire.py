"""How the reading child (``rows_child``) hands rows to the replaying process: a pipe of messages.

A message is an 8-byte header (the JSON part's length and the binary part's, u32 LE), a JSON
object, then its blobs back to back: ``{"k": kind, ..., "b": [blob lengths]}``. Inside the JSON a
bytes value is ``{"$b": i}`` (the i-th blob) and a NumPy array ``{"$a": i, "t": dtype}``; nothing
else is special. JSON and bytes only, so the receiving side unpickles nothing and runs nothing
the child sends, and every length is checked before it is read: a child that went wrong (a
crafted file it read) can make the receiver stop, not crash or allocate without bound.
"""

from __future__ import annotations

import json
import struct

TYPE_CHECKING = False
if TYPE_CHECKING:  # the reading child starts without ``typing``
    from typing import Any

HEAD = struct.Struct("<II")

MAX_JSON = 64 << 20
"""Longest JSON part of one message (a row's texts), bytes."""

_DTYPES = frozenset(["|u1", "<u2", "<u4", "<f4", "<i8", "<u8", "<i4", "<i2", "|i1", "<f8"])
"""The array dtypes a row may carry (image buffers, depth planes)."""


class WireError(ValueError):
    """A message that does not follow this framing."""


class Raw:
    """An array's bytes and NumPy dtype string, sent as an array (the child has no NumPy)."""

    __slots__ = ("data", "dtype")

    def __init__(self, data: bytes, dtype: str) -> None:
        self.data, self.dtype = data, dtype


def encode(kind: str, **fields: Any) -> bytes:
    """One message: ``fields`` (JSON values, bytes, NumPy arrays, nested in lists and dicts)."""
    blobs: list[bytes] = []

    def pack(v: Any) -> Any:
        if isinstance(v, Raw):
            blobs.append(v.data)
            return {"$a": len(blobs) - 1, "t": v.dtype}
        if isinstance(v, (bytes, bytearray, memoryview)):
            blobs.append(bytes(v))
            return {"$b": len(blobs) - 1}
        if hasattr(v, "dtype") and hasattr(v, "tobytes") and getattr(v, "ndim", 0) == 1:
            blobs.append(v.tobytes())
            return {"$a": len(blobs) - 1, "t": v.dtype.str}
        if isinstance(v, dict):
            return {str(k): pack(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [pack(x) for x in v]
        if hasattr(v, "item") and callable(v.item):  # a NumPy scalar
            return v.item()
        return v if v is None or isinstance(v, (str, int, float, bool)) else None

    body = pack(fields)
    body["k"] = kind
    body["b"] = [len(b) for b in blobs]
    text = json.dumps(body, allow_nan=True).encode()
    return HEAD.pack(len(text), sum(body["b"])) + text + b"".join(blobs)


def sizes(head: bytes, max_blobs: int) -> tuple[int, int]:
    """The JSON and binary parts' lengths a message's header declares, checked."""
    n_json, n_blobs = HEAD.unpack(head)
    if n_json > MAX_JSON or n_blobs > max_blobs:
        raise WireError(f"a message declares {n_json} + {n_blobs} bytes")
    return n_json, n_blobs


def decode(text: bytes, blob: bytes) -> dict[str, Any]:
    """A message's fields, its blobs put back (bytes, NumPy arrays)."""
    import numpy as np

    try:
        body = json.loads(text)
    except (json.JSONDecodeError, UnicodeDecodeError, RecursionError) as e:
        raise WireError(f"unreadable message ({type(e).__name__})") from None
    lens = body.get("b") if isinstance(body, dict) else None
    if not isinstance(lens, list) or not all(isinstance(n, int) and n >= 0 for n in lens) or sum(lens) != len(blob):
        raise WireError("a message's blobs do not add up")
    starts = [0]
    for n in lens:
        starts.append(starts[-1] + n)
    view = memoryview(blob)

    def piece(i: Any) -> memoryview:
        if not isinstance(i, int) or not 0 <= i < len(lens):
            raise WireError("a message names a blob it does not have")
        return view[starts[i]:starts[i + 1]]

    def unpack(v: Any) -> Any:
        if isinstance(v, dict):
            if v.keys() == {"$b"}:
                return bytes(piece(v["$b"]))
            if v.keys() == {"$a", "t"}:
                if v["t"] not in _DTYPES:
                    raise WireError(f"a message's array has dtype {str(v['t'])[:10]!r}")
                data = piece(v["$a"])
                if len(data) % np.dtype(v["t"]).itemsize:
                    raise WireError("a message's array is not whole items")
                return np.frombuffer(data, np.dtype(v["t"]))
            return {k: unpack(x) for k, x in v.items()}
        if isinstance(v, list):
            return [unpack(x) for x in v]
        return v

    return unpack(body)
