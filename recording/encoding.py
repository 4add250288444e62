"""CDR encoding of the recording's messages with mcap-ros2-support's encoders, one per type, made once.

An OccupancyGrid's cells (int8[], its last field) are written in one piece instead of cell by cell: the
generic encoder takes a Python call per cell, too slow for maps of 10^5 cells several times a minute.
The result is byte for byte what the generic encoder writes (tests/test_recording.py checks it).
"""
from __future__ import annotations

import functools
import struct

import numpy as np

from recording.ros2_defs import definition

OCCUPANCY_GRID = "nav_msgs/OccupancyGrid"


class Encoders:
    def __init__(self):
        from mcap_ros2._dynamic import serialize_dynamic  # the package's encoder; imported only when recording

        self._serialize = serialize_dynamic
        self._by_type: dict = {}

    def encoder(self, schema: str):
        if schema not in self._by_type:
            self._by_type[schema] = self._serialize(schema, definition(schema))[schema]
        return self._by_type[schema]

    def encode(self, schema: str, msg: dict) -> bytes:
        if schema == OCCUPANCY_GRID:
            cells = np.ascontiguousarray(msg["data"], dtype=np.int8)
            head = self.encoder(schema)({**msg, "data": []})  # ends in the empty array's uint32 length
            return head[:-4] + struct.pack("<I", cells.size) + cells.tobytes()
        return self.encoder(schema)(msg)


@functools.cache
def _grid_decoder():
    from mcap_ros2._dynamic import generate_dynamic

    return generate_dynamic(OCCUPANCY_GRID, definition(OCCUPANCY_GRID))[OCCUPANCY_GRID]


def decode_occupancy_grid(data: bytes):
    """(message, cells) of a CDR nav_msgs/OccupancyGrid: the message as mcap-ros2-support decodes it but
    with empty ``data``, and the cells as an int8 (height, width) array read in one piece.

    The cells' uint32 length sits 4-aligned right before them, at the end: the first offset p where it
    says exactly the bytes that follow, and where the fields before it decode to width * height cells.
    """
    decoder = _grid_decoder()
    n = (len(data) - 4) // 4
    lengths = np.frombuffer(data, dtype="<u4", count=n, offset=4)  # the uint32 at each aligned offset 4 + 4i
    offsets = 4 + 4 * np.arange(n)
    for p in offsets[lengths == len(data) - offsets - 4]:
        head = decoder(data[:p] + b"\0\0\0\0")
        if head.info.width * head.info.height == len(data) - p - 4:
            cells = np.frombuffer(data, dtype=np.int8, offset=p + 4).reshape(head.info.height, head.info.width)
            return head, cells
    raise ValueError("not an OccupancyGrid whose cells match its width and height")
