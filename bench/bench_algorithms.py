"""Benchmark: the core grid algorithms, each against a same-size numpy baseline timed in the same run.

Run from the repo root: ``python bench/bench_algorithms.py``.

Times the operations the unit tests used to time (those tests now only check behaviour):

* ``mapcore.geodesic.distance_field`` on a 400 x 300 grid (random 2 % obstacles, walls with doors),
* ``world.geometry.walls_from_grid`` on a random 600 x 600 ternary grid,
* ``agents.mapping.LogOddsGrid.update`` for one 360-beam scan in a 6 x 6 m room,
* ``agents.planner.plan`` on the built-in house map (scenarios/house_map.yaml), three start/goal pairs.

This machine is shared and noisy, so absolute times say little on their own. Each case is timed
interleaved with a baseline of comparable size, ``np.sort`` of a random float64 array with as many
elements as the cells (or beam samples) the case processes, and the table gives the ratio of the
medians: case / baseline. Load that slows both cancels out in the ratio. Each case is capped at a
few seconds, so the whole run stays well under 60 s.
"""
from __future__ import annotations

import gc
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from agents.mapping import LogOddsGrid  # noqa: E402
from bench.common import doored_walls_grid, room_scan  # noqa: E402
from agents.planner import plan  # noqa: E402
from mapcore.geodesic import distance_field  # noqa: E402
from mapcore.traversability import traversable  # noqa: E402
from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta, cell_to_world, world_to_cell  # noqa: E402
from mapcore.mapio import load_map  # noqa: E402
from world.geometry import walls_from_grid  # noqa: E402

MAX_REPEATS = 60
CASE_BUDGET_S = 8.0      # per case, op + baseline together
WARMUP = 2
ROBOT_RADIUS = 0.2       # scenarios/house.yaml robot.radius


def sort_baseline(n: int, seed: int = 0):
    """np.sort of a fresh copy of an n-element random float64 array (copy included, it is tiny)."""
    a = np.random.default_rng(seed).random(n)
    return lambda: np.sort(a)


def measure(op, baseline, max_repeats: int = MAX_REPEATS, budget_s: float = CASE_BUDGET_S):
    """Time op and baseline alternately; returns (op_times, base_times) in seconds."""
    for _ in range(WARMUP):
        op()
        baseline()
    t_op, t_base = [], []
    gc.collect()
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        start = time.perf_counter()
        for i in range(max_repeats):
            # Alternate the order so neither side always runs right after the other's cache effects.
            pair = ((op, t_op), (baseline, t_base)) if i % 2 == 0 else ((baseline, t_base), (op, t_op))
            for fn, out in pair:
                t0 = time.perf_counter()
                fn()
                out.append(time.perf_counter() - t0)
            if i >= 4 and time.perf_counter() - start > budget_s:
                break
    finally:
        if was_enabled:
            gc.enable()
    return np.array(t_op), np.array(t_base)


# ------------------------------------------------------------------ cases
def case_distance_field():
    # tests/test_geodesic.py::test_400x300_field_reaches_most_cells checks this field reaches the grid.
    g = doored_walls_grid()
    trav = traversable(g, 0.05, 0.0)
    return ("geodesic.distance_field 400x300", lambda: distance_field(trav, (150, 200), 0.05),
            g.size, f"sort {g.size}")


def case_walls_from_grid():
    big = np.random.default_rng(0).choice(np.array([UNKNOWN, FREE, OCCUPIED], dtype=np.int8), (600, 600))
    meta = GridMeta(0.05, -15.0, -15.0)
    assert walls_from_grid(big, meta).shape[1] == 4
    return ("geometry.walls_from_grid 600x600", lambda: walls_from_grid(big, meta),
            big.size, f"sort {big.size}")


def case_scan_update():
    m = LogOddsGrid()
    pose = (0.3, -0.2, 0.7)
    inc = 2 * math.pi / 360
    scan = room_scan(pose, half=3.0, noise=0.01, rng=np.random.default_rng(2))
    m.update(pose, scan, inc)
    assert (m.to_grid() == OCCUPIED).any() and (m.to_grid() == FREE).any()
    # update() samples every beam at half-cell steps out to range_max: 360 x (ceil(3.5 / 0.025) + 1).
    samples = 360 * (int(math.ceil(3.5 / (m.resolution / 2))) + 1)
    return ("mapping.LogOddsGrid.update 360 beams", lambda: m.update(pose, scan, inc),
            samples, f"sort {samples}")


def house_pairs(grid, meta, n_random=2, seed=5):
    """Start/goal world points on the house map: source -> farthest reachable cell, plus seeded pairs
    of well-clear reachable cells. Every pair is checked to have a plan."""
    clear = traversable(grid, meta.resolution, ROBOT_RADIUS + 0.1)
    src = tuple(int(v) for v in world_to_cell(meta, -3.0, 1.0))   # scenarios/house.yaml source
    f = distance_field(clear, src, meta.resolution)
    reach = np.isfinite(f.dist)
    far = np.unravel_index(np.argmax(np.where(reach, f.dist, -1.0)), f.dist.shape)
    cells = [(f.source, far)]
    pool = np.argwhere(reach)
    rng = np.random.default_rng(seed)
    for _ in range(n_random):
        a, b = pool[rng.choice(len(pool), 2, replace=False)]
        cells.append((tuple(a), tuple(b)))
    pairs = []
    for a, b in cells:
        sa = tuple(float(v) for v in cell_to_world(meta, *a))
        sb = tuple(float(v) for v in cell_to_world(meta, *b))
        assert plan(grid, meta, sa, sb, ROBOT_RADIUS) is not None, (sa, sb)
        pairs.append((sa, sb))
    return pairs


def case_plan_house():
    grid, meta = load_map(ROOT / "scenarios" / "house_map.yaml")
    pairs = house_pairs(grid, meta)

    def op():
        for start, goal in pairs:
            plan(grid, meta, start, goal, ROBOT_RADIUS)

    h, w = grid.shape
    n = len(pairs) * grid.size
    return (f"planner.plan house {w}x{h}, {len(pairs)} plans", op, n, f"sort {n}")


def main() -> None:
    wall0 = time.perf_counter()
    cases = [case_distance_field, case_walls_from_grid, case_scan_update, case_plan_house]
    rows = []
    for make in cases:
        label, op, n, base_label = make()
        t_op, t_base = measure(op, sort_baseline(n))
        med, p95 = np.median(t_op), np.percentile(t_op, 95)
        bmed, bp95 = np.median(t_base), np.percentile(t_base, 95)
        rows.append((label, len(t_op), med, p95, base_label, bmed, bp95, med / bmed, p95 / bp95))

    print(f"numpy {np.__version__}, python {sys.version.split()[0]}; times in ms; "
          f"ratio = case / baseline (same run, interleaved)")
    hdr = (f"{'case':40s} {'n':>3s} {'median':>8s} {'p95':>8s}  {'baseline':13s} {'median':>7s} "
           f"{'p95':>7s}  {'ratio med':>9s} {'ratio p95':>9s}")
    print(hdr)
    print("-" * len(hdr))
    for label, n, med, p95, bl, bmed, bp95, r, rp in rows:
        print(f"{label:40s} {n:3d} {med * 1e3:8.2f} {p95 * 1e3:8.2f}  {bl:13s} {bmed * 1e3:7.2f} "
              f"{bp95 * 1e3:7.2f}  {r:9.2f} {rp:9.2f}")
    print(f"total {time.perf_counter() - wall0:.1f} s")


if __name__ == "__main__":
    main()
