"""Central's relay-tree plan (central/tree_policy.py) on a large map: CPU seconds per plan.

The campus's true map with everything farther than R metres from the source made unknown stands for a
merged map part-way through a run, with the team at its start poses; the office the same way is the
baseline in the same run (the ratio holds on a busy machine where the seconds do not). Central plans
once per iteration inside one tick, so this is the tick the world waits for (docs/architecture.md,
``Working``).

    python bench/bench_tree_plan.py                       # campus 30 robots at 4 m, R = 10, 14, 20, 30 m
    python bench/bench_tree_plan.py --radii 14 --repeat 3
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from central.tree_policy import TreePolicy  # noqa: E402
from mapcore.grid import UNKNOWN  # noqa: E402
from world.scenario import load_scenario  # noqa: E402


def explored(scenario, radius_m: float) -> np.ndarray:
    """The true map with every cell farther than ``radius_m`` from the source unknown."""
    g, meta = scenario.grid.copy(), scenario.meta
    h, w = g.shape
    x = meta.origin_x + (np.arange(w) + 0.5) * meta.resolution
    y = meta.origin_y + (np.arange(h) + 0.5) * meta.resolution
    far = (x[None, :] - scenario.source[0]) ** 2 + (y[:, None] - scenario.source[1]) ** 2 > radius_m ** 2
    g[far] = UNKNOWN
    return g


def plan_cpu(scenario, radius_m: float, repeat: int) -> tuple[float, int]:
    """Median CPU seconds of one plan, and its views."""
    grid = explored(scenario, radius_m)
    lidar = scenario.lidar.range_max
    robots = [tuple(p[:2]) for p in scenario.start_poses]
    cpu, views = [], 0
    for _ in range(repeat):
        policy = TreePolicy(scenario.source, scenario.radio.range_m, lidar, scenario.robot.radius,
                            scenario.frontiers.min_size_cells)
        t0 = time.process_time()
        views = policy.plan(grid, scenario.meta, robots).views
        cpu.append(time.process_time() - t0)
    return float(np.median(cpu)), views


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robots", type=int, default=30)
    ap.add_argument("--range", type=float, default=4.0, dest="range_m")
    ap.add_argument("--radii", type=float, nargs="+", default=[10.0, 14.0, 20.0, 30.0],
                    help="explored radius around the source (m)")
    ap.add_argument("--repeat", type=int, default=1)
    args = ap.parse_args(argv)
    base_sc = load_scenario("office", robots=4, range_m=args.range_m)
    base, base_views = plan_cpu(base_sc, 6.0, args.repeat)
    print(f"baseline: office, 4 robots at {args.range_m:g} m, 6 m explored: {base:.2f} CPU s, {base_views} views")
    sc = load_scenario("campus", robots=args.robots, range_m=args.range_m)
    for r in args.radii:
        cpu, views = plan_cpu(sc, r, args.repeat)
        print(f"campus, {args.robots} robots at {args.range_m:g} m, {r:g} m explored: {cpu:.2f} CPU s per plan "
              f"({cpu / max(base, 1e-9):.1f}x the baseline), {views} views")
    return 0


if __name__ == "__main__":
    sys.exit(main())
