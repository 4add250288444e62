"""Lidar throughput: numpy Lidar.scan against pymunk per-ray segment_query_first on the same walls.

Run: python bench/bench_lidar.py [map_name]   (default aws_small_house, from the shared maps folder:
../shared/maps beside the checkout, or $RELAYMAP_SHARED/maps; see bench/common.py)
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pymunk

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench.common import load_shared_map  # noqa: E402
from mapcore.grid import FREE, cell_to_world  # noqa: E402
from world.geometry import boundary_segments, rect_edges, walls_from_grid  # noqa: E402
from world.lidar import Lidar  # noqa: E402
from world.physics import Physics  # noqa: E402


def random_free_poses(grid, meta, n, rng):
    free = np.argwhere(grid == FREE)
    pick = free[rng.choice(len(free), n)]
    xs, ys = cell_to_world(meta, pick[:, 0], pick[:, 1])
    return list(zip(xs.tolist(), ys.tolist(), rng.uniform(-math.pi, math.pi, n).tolist()))


def time_numpy(lidar, poses, repeats=3):
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for p in poses:
            lidar.scan(p)
        best = min(best, time.perf_counter() - t0)
    return len(poses) * lidar.n_beams / best


def time_pymunk(space, poses, n_beams, range_max):
    filt = pymunk.ShapeFilter()
    step = 2.0 * math.pi / n_beams
    t0 = time.perf_counter()
    for x, y, th in poses:
        for i in range(n_beams):
            a = th + i * step
            space.segment_query_first((x, y), (x + range_max * math.cos(a), y + range_max * math.sin(a)),
                                      0, filt)
    return len(poses) * n_beams / (time.perf_counter() - t0)


def main() -> None:
    name = sys.argv[1] if len(sys.argv) > 1 else "aws_small_house"
    grid, meta = load_shared_map(name)
    rects = walls_from_grid(grid, meta)
    edges = rect_edges(rects)
    bounds = boundary_segments(grid, meta)
    poses = random_free_poses(grid, meta, 1000, np.random.default_rng(1))
    space = Physics(rects).space
    print(f"map {name}: {grid.shape[1]}x{grid.shape[0]} cells, {len(rects)} wall boxes, "
          f"{len(edges)} box edges, {len(bounds)} boundary segments; 360 beams, 3.5 m, {len(poses)} poses")
    pm = time_pymunk(space, poses[:200], 360, 3.5)
    print(f"  pymunk segment_query_first per ray : {pm / 1e6:6.3f} M rays/s")
    for label, segs, one_sided in (("box edges", edges, False), ("box edges, one-sided", edges, True),
                                   ("boundary", bounds, False), ("boundary, one-sided", bounds, True)):
        lidar = Lidar(segs, one_sided=one_sided)
        r = time_numpy(lidar, poses)
        print(f"  numpy Lidar.scan, {label:21s}: {r / 1e6:6.3f} M rays/s  ({r / pm:5.1f}x pymunk)")


if __name__ == "__main__":
    main()
