"""Benchmark: vectorised frontier extraction against the literal Algorithm 5 transcription.

Run: ``python bench/bench_frontiers.py``. Builds a 2000 x 2000 map with about 3 M known cells (a grid of
rooms joined by doors, with unexplored blotches and an unexplored band), times
``mapcore.frontiers.extract`` and ``extract_reference`` in the same run, checks that they return the
same frontiers, and prints both times and the ratio. Exits non-zero if they disagree or the speed-up is
below 100x.
"""
from __future__ import annotations

import os
import sys
import time

import cv2
import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from mapcore.frontiers import extract, extract_reference  # noqa: E402
from mapcore.grid import FREE, OCCUPIED, UNKNOWN  # noqa: E402

SIZE = 2000
PITCH = 50          # room size in cells, walls included
WALL = 2            # wall thickness in cells
DOOR = 12           # door width in cells
MIN_SIZE = 5


def build_map(seed: int = 7) -> np.ndarray:
    rng = np.random.default_rng(seed)
    grid = np.full((SIZE, SIZE), FREE, np.int8)
    # Room walls on a regular lattice; each wall segment between two junctions gets one door at a
    # random place, so every room is reachable and corridors of doors wind through the building.
    for k in range(0, SIZE, PITCH):
        grid[k:k + WALL, :] = OCCUPIED
        grid[:, k:k + WALL] = OCCUPIED
    for k in range(0, SIZE, PITCH):
        for j in range(0, SIZE, PITCH):
            d = j + WALL + int(rng.integers(2, PITCH - WALL - DOOR - 2))
            if rng.random() < 0.85:
                grid[k:k + WALL, d:d + DOOR] = FREE      # door in the horizontal wall
            d = j + WALL + int(rng.integers(2, PITCH - WALL - DOOR - 2))
            if rng.random() < 0.85:
                grid[d:d + DOOR, k:k + WALL] = FREE      # door in the vertical wall
    # Clutter: small obstacles inside rooms.
    for _ in range(3000):
        r, c = rng.integers(0, SIZE, 2)
        grid[r:r + rng.integers(1, 5), c:c + rng.integers(1, 5)] = OCCUPIED
    # Unexplored space: a band along one side plus many blotches of various sizes.
    unknown = np.zeros((SIZE, SIZE), np.uint8)
    unknown[:, SIZE - 260:] = 1
    for _ in range(500):
        r, c = (int(v) for v in rng.integers(0, SIZE, 2))
        cv2.circle(unknown, (c, r), int(rng.integers(5, 30)), 1, -1)
    for _ in range(100):
        r, c = (int(v) for v in rng.integers(0, SIZE, 2))
        cv2.rectangle(unknown, (c, r), (c + int(rng.integers(10, 60)), r + int(rng.integers(10, 60))), 1, -1)
    # The robots start in a fully explored room in the middle.
    m = SIZE // 2
    unknown[m + WALL:m + PITCH, m + WALL:m + PITCH] = 0
    grid[unknown.astype(bool)] = UNKNOWN
    return grid


def same(a, b) -> bool:
    if len(a) != len(b):
        return False
    for x, y in zip(a, b):
        if not (x.size == y.size and np.array_equal(x.cells, y.cells) and x.mean == y.mean
                and x.point == y.point):
            return False
    return True


def main() -> int:
    grid = build_map()
    known = int((grid != UNKNOWN).sum())
    src = (SIZE // 2 + PITCH // 2, SIZE // 2 + PITCH // 2)
    print(f"grid {grid.shape[0]}x{grid.shape[1]}, known cells {known:,}, source {src}, min_size {MIN_SIZE}")

    extract(grid, src, MIN_SIZE)  # warm-up (imports, allocator)
    runs = []
    for _ in range(5):
        t0 = time.perf_counter()
        fast = extract(grid, src, MIN_SIZE)
        runs.append(time.perf_counter() - t0)
    t_fast = min(runs)
    print(f"extract:           {t_fast * 1e3:8.1f} ms (best of 5; median {np.median(runs) * 1e3:.1f} ms), "
          f"{len(fast)} frontiers, {sum(f.size for f in fast):,} frontier cells")

    t0 = time.perf_counter()
    ref = extract_reference(grid, src, MIN_SIZE)
    t_ref = time.perf_counter() - t0
    print(f"extract_reference: {t_ref * 1e3:8.1f} ms, {len(ref)} frontiers")

    agree = same(fast, ref)
    ratio = t_ref / t_fast
    print(f"agree: {agree}   ratio reference/extract: {ratio:.0f}x")
    if not agree:
        print("FAIL: extract and extract_reference disagree")
        return 1
    if ratio < 100:
        print("FAIL: speed-up below 100x")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
