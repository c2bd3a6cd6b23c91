"""Reading one field of a decoded message map: the validation rules every decoder shares.

Each reader takes the msgpack map ``d``, the field ``key`` and the message ``tag`` (for the
error text) and returns the value or raises :class:`MessageError`.
"""

from __future__ import annotations

import math
import re
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm.wire.keys import NAME_PATTERN as _NAME

__all__ = [
    "MessageError",
    "count",
    "finite",
    "float_array",
    "ident",
    "integer",
    "need",
    "number",
    "pair",
    "text",
    "valid_ids",
]


class MessageError(ValueError):
    """Bytes that are not a valid message. ``reason`` is a short category for counting:
    ``oversized``, ``malformed``, ``version``, ``type``, ``field``, ``nonfinite``."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


def need(d: dict[str, Any], key: str, kinds: type | tuple[type, ...], tag: str) -> Any:
    if key not in d:
        raise MessageError("field", f"{tag}: missing field {key!r}")
    v = d[key]
    if isinstance(v, bool) and bool not in (kinds if isinstance(kinds, tuple) else (kinds,)):
        raise MessageError("field", f"{tag}: field {key!r} has type bool")
    if not isinstance(v, kinds):
        raise MessageError("field", f"{tag}: field {key!r} has type {type(v).__name__}")
    return v


def finite(x: float, key: str, tag: str) -> float:
    x = float(x)
    if not math.isfinite(x):
        raise MessageError("nonfinite", f"{tag}: field {key!r} is {x}")
    return x


def number(d: dict[str, Any], key: str, tag: str) -> float:
    return finite(need(d, key, (int, float), tag), key, tag)


def pair(d: dict[str, Any], key: str, tag: str) -> tuple[float, float]:
    v = need(d, key, list, tag)
    if len(v) != 2 or not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
        raise MessageError("field", f"{tag}: field {key!r} must be two numbers")
    return (finite(v[0], key, tag), finite(v[1], key, tag))


def float_array(d: dict[str, Any], key: str, tag: str, n: int, per: int) -> NDArray[np.float64]:
    raw = need(d, key, bytes, tag)
    if len(raw) != n * per * 8:
        raise MessageError(
            "field", f"{tag}: field {key!r} has {len(raw)} bytes, want {n * per * 8}"
        )
    a = np.frombuffer(raw, dtype="<f8")  # read-only, no copy (a native float64 here)
    if a.dtype != np.float64:
        a = a.astype(np.float64)
    if not np.isfinite(a).all():
        raise MessageError("nonfinite", f"{tag}: field {key!r} has NaN or inf")
    return a.reshape((n, per) if per > 1 else (n,))


def text(d: dict[str, Any], key: str, tag: str, default: str | None = None) -> str:
    if default is not None and key not in d:
        return default
    return str(need(d, key, str, tag))


def ident(d: dict[str, Any], key: str, tag: str) -> str:
    v = text(d, key, tag)
    if not _NAME.match(v):
        raise MessageError("field", f"{tag}: field {key!r} is not a valid id: {v!r}")
    return v


def integer(d: dict[str, Any], key: str, tag: str) -> int:
    return int(need(d, key, int, tag))


def count(d: dict[str, Any], key: str, tag: str) -> int:
    """An optional non-negative integer field (0 when absent)."""
    if key not in d:
        return 0
    v = integer(d, key, tag)
    if v < 0:
        raise MessageError("field", f"{tag}: field {key!r} is negative")
    return v


_IDS = re.compile(r"(?:[A-Za-z0-9_.\-]{1,64}\n)*")
_IDS_VALID: set[str] = set()  # id lists (joined) found valid: a neighbourhood repeats its ids
_IDS_VALID_MAX = 1024


def valid_ids(ids: list[Any]) -> bool:
    """Whether every item is a valid id (:data:`swarm.wire.keys.NAME_PATTERN`), in one pass of
    a regular expression over the ids joined by newlines (no valid id has one: a string with
    one adds a separator, so the count is checked; ``join`` refuses what is not a string). A
    list found valid is remembered (a neighbourhood sends the same ids tick after tick)."""
    if not ids:
        return True
    try:
        joined = "\n".join(ids) + "\n"
    except TypeError:
        return False
    if joined.count("\n") != len(ids):
        return False
    if joined in _IDS_VALID:
        return True
    ok = _IDS.fullmatch(joined) is not None
    if ok:
        if len(_IDS_VALID) >= _IDS_VALID_MAX:
            _IDS_VALID.clear()
        _IDS_VALID.add(joined)
    return ok
