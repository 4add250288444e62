"""msgpack encoding with schema validation, and the rejection log.

Every message is a msgpack map ``{"_v": version, "_t": type, ...fields}``. ``decode`` checks size, msgpack
well-formedness, version, type and every field's type, and raises ``FrameError(reason)``; it never
raises anything else. ``RejectLog`` counts rejected frames per reason and logs each reason's first few
occurrences, so garbage cannot flood the log.
"""
from __future__ import annotations

import dataclasses
import logging
import math
import threading
import zlib
from typing import Any, Callable

import msgpack
import numpy as np

VERSION = 1
MAX_MESSAGE_BYTES = 4 * 1024 * 1024


class FrameError(ValueError):
    """A frame that cannot be accepted; ``reason`` is a short machine-friendly phrase."""

    def __init__(self, reason: str):
        super().__init__(reason)
        self.reason = reason


# ---- field validators: each returns the normalised value or raises FrameError ----

Validator = Callable[[Any, str], Any]


def _int(v, name):
    if isinstance(v, bool) or not isinstance(v, int):
        raise FrameError(f"field {name}: expected int")
    return v


def _float(v, name):
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise FrameError(f"field {name}: expected number")
    return float(v)


def _finite(v, name):
    v = _float(v, name)
    if not math.isfinite(v):
        raise FrameError(f"field {name}: not finite")
    return v


def _str(v, name):
    if not isinstance(v, str) or len(v) > 256:
        raise FrameError(f"field {name}: expected short str")
    return v


def _bytes(v, name):
    if not isinstance(v, (bytes, bytearray)):
        raise FrameError(f"field {name}: expected bytes")
    return bytes(v)


def _bool(v, name):
    if not isinstance(v, bool):
        raise FrameError(f"field {name}: expected bool")
    return v


def list_of(item: Validator, max_len: int = 100_000) -> Validator:
    # ints and bytes need no normalising: a list of nothing else passes whole, without a call per element
    # (a distance vector's lists are most of what a node decodes in a large team)
    exact = {_int: int, _bytes: bytes}.get(item)

    def check(v, name):
        if not isinstance(v, (list, tuple)) or len(v) > max_len:
            raise FrameError(f"field {name}: expected list")
        if exact is not None and all(type(x) is exact for x in v):
            return list(v)
        inner = f"{name}[]"
        return [item(x, inner) for x in v]

    return check


def floats(n: int) -> Validator:
    """A list of exactly ``n`` finite numbers (a pose, a point)."""

    def check(v, name):
        if not isinstance(v, (list, tuple)) or len(v) != n:
            raise FrameError(f"field {name}: expected {n} numbers")
        return tuple(_finite(x, name) for x in v)

    return check


def optional(inner: Validator) -> Validator:
    def check(v, name):
        return None if v is None else inner(v, name)

    return check


def dict_of(key: Validator, value: Validator, max_len: int = 10_000) -> Validator:
    def check(v, name):
        if not isinstance(v, dict) or len(v) > max_len:
            raise FrameError(f"field {name}: expected map")
        return {key(k, f"{name} key"): value(x, f"{name}[{k!r}]") for k, x in v.items()}

    return check


INT, FLOAT, FINITE, STR, BYTES, BOOL = _int, _float, _finite, _str, _bytes, _bool

# ---- registry ----

_SCHEMAS: dict[str, tuple[type, dict[str, Validator]]] = {}


def message(type_name: str, **fields: Validator):
    """Class decorator: register a dataclass as wire message ``type_name`` with field validators."""

    def wrap(cls):
        cls = dataclasses.dataclass(cls)
        names = [f.name for f in dataclasses.fields(cls)]
        missing = set(names) ^ set(fields)
        if missing:
            raise TypeError(f"{type_name}: validators do not match fields: {sorted(missing)}")
        cls.TYPE = type_name
        _SCHEMAS[type_name] = (cls, fields)
        return cls

    return wrap


def _plain(v):
    if isinstance(v, tuple):
        return [_plain(x) for x in v]
    if isinstance(v, list):
        return [_plain(x) for x in v]
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if hasattr(v, "item") and not isinstance(v, (bytes, bytearray)):
        return v.item()  # numpy scalar
    return v


def encode(msg) -> bytes:
    """Serialise a registered message dataclass."""
    body = {"_v": VERSION, "_t": msg.TYPE}
    for f in dataclasses.fields(msg):
        body[f.name] = _plain(getattr(msg, f.name))
    return msgpack.packb(body, use_bin_type=True)


def decode(data, *expected: type):
    """Parse and validate ``data`` (bytes, or a transport's payload that has a length and converts to
    bytes, such as a Zenoh ZBytes: its size is checked before it is copied); if ``expected`` classes are
    given the type must be one of them."""
    if not isinstance(data, (bytes, bytearray, memoryview)) and not hasattr(data, "__bytes__"):
        raise FrameError("not bytes")
    if len(data) > MAX_MESSAGE_BYTES:
        raise FrameError("oversized")
    try:
        body = msgpack.unpackb(bytes(data), raw=False, strict_map_key=False, use_list=True)
    except Exception:  # msgpack raises many types on garbage
        raise FrameError("bad msgpack") from None
    if not isinstance(body, dict):
        raise FrameError("not a map")
    if body.get("_v") != VERSION:
        raise FrameError("wrong version")
    type_name = body.get("_t")
    entry = _SCHEMAS.get(type_name) if isinstance(type_name, str) else None
    if entry is None:
        raise FrameError("unknown type")
    cls, fields = entry
    if expected and cls not in expected:
        raise FrameError(f"unexpected type {type_name}")
    if len(body) != len(fields) + 2:
        extra = set(body) - set(fields) - {"_v", "_t"}
        raise FrameError(f"unknown fields {sorted(map(str, extra))}" if extra else "missing fields")
    values = {}
    for name, check in fields.items():
        if name not in body:
            raise FrameError(f"missing field {name}")
        values[name] = check(body[name], name)
    return cls(**values)


def deflate_cells(grid: np.ndarray) -> bytes:
    """An occupancy grid's cells as they travel: zlib of the int8 cells, row-major."""
    return zlib.compress(np.ascontiguousarray(grid, dtype=np.int8).tobytes(), 6)


def inflate_cells(cells: bytes, rows: int, cols: int, max_cells: int) -> np.ndarray:
    """The (rows, cols) int8 grid of ``deflate_cells``; FrameError unless the declared shape is at most
    ``max_cells`` and the data inflates to exactly that many cells.

    Bounded before it allocates: a small message that would inflate to gigabytes (a zip bomb) stops at
    rows * cols + 1 bytes.
    """
    if rows < 0 or cols < 0:
        raise FrameError("map shape negative")
    n = rows * cols
    if n > max_cells:
        raise FrameError("map larger than the mission allows")
    inflater = zlib.decompressobj()
    try:
        raw = inflater.decompress(cells, n + 1)
    except zlib.error:
        raise FrameError("map cells do not inflate") from None
    if len(raw) != n or not inflater.eof or inflater.unconsumed_tail or inflater.unused_data:
        raise FrameError("map cells do not match the declared shape")
    return np.frombuffer(raw, dtype=np.int8).reshape(rows, cols)


MIN_MAP_RESOLUTION_M = 0.01


def inflate_map(cells: bytes, rows: int, cols: int, resolution: float, max_side_m: float) -> np.ndarray:
    """``inflate_cells`` for a map message: FrameError unless its cells are at least 1 cm and it spans at
    most ``max_side_m`` metres each way, so the allocation is bounded by (max_side_m / 1 cm) squared."""
    if not resolution >= MIN_MAP_RESOLUTION_M:
        raise FrameError("map resolution below 1 cm")
    if max(rows, cols) * resolution > max_side_m:
        raise FrameError("map larger than the mission allows")
    return inflate_cells(cells, rows, cols, rows * cols)


class RejectLog:
    """Counts rejected frames by reason and by key; logs the first ``log_first`` of each reason, then every
    1000th. Keys beyond ``MAX_KEYS`` distinct ones are counted together under "other". Safe to call from
    a transport's callback thread and the node's own loop at once."""

    MAX_KEYS = 256

    def __init__(self, who: str, logger: logging.Logger | None = None, log_first: int = 3):
        self.who = who
        self.log = logger or logging.getLogger(who)
        self.log_first = log_first
        self.by_reason: dict[str, int] = {}
        self.by_key: dict[str, int] = {}
        self._lock = threading.Lock()

    def __getstate__(self):  # saved with its node (protocol/snapshot.py); the lock is the process's own
        state = dict(self.__dict__)
        del state["_lock"]
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._lock = threading.Lock()

    @property
    def total(self) -> int:
        return sum(self.by_reason.values())

    def reject(self, key: str, reason: str) -> None:
        with self._lock:
            n = self.by_reason.get(reason, 0) + 1
            self.by_reason[reason] = n
            k = key if key in self.by_key or len(self.by_key) < self.MAX_KEYS else "other"
            self.by_key[k] = self.by_key.get(k, 0) + 1
        if n <= self.log_first or n % 1000 == 0:
            self.log.warning("%s rejected a frame on %s: %s (%d so far for this reason)", self.who, key, reason, n)

    def decode(self, key: str, data, *expected):
        """``decode`` that never raises: returns the message or None (and counts the rejection)."""
        try:
            return decode(data, *expected)
        except FrameError as e:
            self.reject(key, e.reason)
            return None
