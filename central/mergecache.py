"""A small bounded cache for feature merging (central.featuremerge): per-map features and per-pair
results, keyed by the content of the maps, so that a re-merge matches only the maps that are new or
have changed since the last call.

Keys come from ``map_key``: a digest of the grid's bytes, shape and dtype and of its GridMeta, so a map
that comes back unchanged (same version) hits, and any changed cell misses. Nothing here knows about
robots or versions; the cache cannot return features of a different map than the one asked about.
"""
from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np

__all__ = ["LRU", "map_key"]


def map_key(grid, meta) -> bytes:
    """Content digest of an occupancy grid and its metadata (resolution, origin)."""
    g = np.ascontiguousarray(grid)
    h = hashlib.blake2b(digest_size=16)
    h.update(repr((g.shape, g.dtype.str, float(meta.resolution), float(meta.origin_x),
                   float(meta.origin_y))).encode())
    h.update(g.data)
    return h.digest()


class LRU:
    """A dict that keeps at most ``size`` entries, dropping the least recently used."""

    _MISSING = object()

    def __init__(self, size: int):
        self.size = size
        self._d: OrderedDict = OrderedDict()
        self.hits = self.misses = 0

    def get(self, key, default=None):
        v = self._d.get(key, self._MISSING)
        if v is self._MISSING:
            self.misses += 1
            return default
        self.hits += 1
        self._d.move_to_end(key)
        return v

    def __contains__(self, key):
        return key in self._d

    def put(self, key, value):
        self._d[key] = value
        self._d.move_to_end(key)
        while len(self._d) > self.size:
            self._d.popitem(last=False)

    def clear(self):
        self._d.clear()
        self.hits = self.misses = 0

    def __len__(self):
        return len(self._d)
