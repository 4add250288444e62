"""Closed-loop SLAM variants over seeds: whole exploration runs, each robot driving its own path.

A replay (bench_slam_team.py) compares variants on one recorded path; in a run a variant drives its own
path, and which drift events that path meets can decide more than the variant (docs/slam.md, "Tools").
This bench runs the scenario to the end for every seed and variant, in process (relaymap/inprocess.py: the
same World, Station and Robot logic as ``relaymap run``, which gives the same figures), with the robots'
trackers built with the variant (``SlamConfig`` fields, as in bench_slam_team.py; the default is what
every robot runs), and prints per run the merged map's occupied / free precision, the completion and the
worst robot's ATE; then per variant the mean and the minimum of the occupied precision over the seeds,
as a ratio to the default's in the same invocation.

    python bench/bench_slam_seeds.py --scenario office --seeds 1 2 3 --variant mate_fix=False --jobs 2
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time
from contextlib import contextmanager
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "bench"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from bench_slam_team import _parse_variant, variant_config  # noqa: E402


@contextmanager
def tracker_variant(variant: dict):
    """Inside: every Robot built builds its tracker with its configuration (range, teammate fixes)
    changed by ``variant`` (``variant_config``); after it, the robots' own tracker again."""
    import agents.robot

    original = agents.robot.PoseTracker
    agents.robot.PoseTracker = lambda grid, config: original(grid, variant_config(config, variant))
    try:
        yield
    finally:
        agents.robot.PoseTracker = original  # a pool worker runs the next variant with a clean tracker


def run_one(scenario: str, robots: int, range_m: float, seed: int, variant: dict, until_s: float | None) -> dict:
    """One in-process run with every robot's tracker built with ``variant``; the evaluator's result."""
    from relaymap.inprocess import run_in_process
    from world.scenario import load_scenario

    with tracker_variant(variant):
        sc = load_scenario(scenario, robots=robots, range_m=range_m, seed=seed)
        res = run_in_process(sc, seed, until_s=until_s)
    worst = max(res["ate"].values(), key=lambda a: a["rmse_m"] or 0.0)
    return {"seed": seed, "occupied_precision": res["map_quality"]["occupied_precision"],
            "free_precision": res["map_quality"]["free_precision"], "completion_pct": res["completion_pct"],
            "worst_ate_rmse_m": worst["rmse_m"], "worst_ate_max_m": worst["max_m"],
            "wall_s": res["wall_time_s"]}


def seed_summary(base: list, runs: list, key: str = "occupied_precision", unit: str = "seeds",
                 tie: float = 0.002) -> str:
    """A variant's ``key`` (the occupied precision) against the default's, run by run: the mean difference
    with its standard error, and on how many runs it is higher or lower by more than ``tie``. One
    closed-loop run swings by up to 0.05 with its path alone (docs/slam.md, "Measured and not taken"),
    so a mean difference within two standard errors is not a change."""
    d = np.array([(r[key] or 0.0) - (b[key] or 0.0) for b, r in zip(base, runs)])
    se = float(d.std(ddof=1) / math.sqrt(len(d))) if len(d) > 1 else math.nan
    word = ("better", "worse") if key.endswith("precision") else ("higher", "lower")
    return (f"{float(d.mean()):+.4f} +- {se:.4f} (standard error) against the default; {word[0]} on"
            f" {int(np.sum(d > tie))}, {word[1]} on {int(np.sum(d < -tie))} of {len(d)} {unit}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="office")
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--range", type=float, default=4.0, dest="range_m")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--until", type=float, default=None, help="sim seconds per run (default: to the end)")
    ap.add_argument("--variant", action="append", default=[],
                    help="as in bench_slam_team.py: SlamConfig fields key=value[,key=value], match.NAME for"
                         " MatchParams fields; run after the default")
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time (one core each)")
    ap.add_argument("--json", action="store_true", help="print the results as one JSON object")
    args = ap.parse_args(argv)
    variants = [("default", {})] + [(v, _parse_variant(v)) for v in args.variant]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
        futures = {(name, seed): pool.submit(run_one, args.scenario, args.robots, args.range_m, seed, kw, args.until)
                   for name, kw in variants for seed in args.seeds}
        results = {name: [futures[(name, seed)].result() for seed in args.seeds] for name, _ in variants}
    if args.json:
        print(json.dumps(results))
        return 0
    for name, runs in results.items():
        print(f"variant {name}:")
        for r in runs:
            print(f"  seed {r['seed']}: occupied / free precision {r['occupied_precision']} / {r['free_precision']},"
                  f" completion {r['completion_pct']} %, worst ATE {r['worst_ate_rmse_m']} / {r['worst_ate_max_m']} m"
                  f" ({r['wall_s']:.0f} s)")
    base = [r["occupied_precision"] or 0.0 for r in results["default"]]
    for name, runs in results.items():
        q = [r["occupied_precision"] or 0.0 for r in runs]
        mean, lo = sum(q) / len(q), min(q)
        print(f"{name}: occupied precision mean {mean:.4f} ({mean / (sum(base) / len(base)):.3f}x default),"
              f" min {lo:.4f} ({lo / min(base):.3f}x default)")
        if name != "default":
            print(f"  paired: {seed_summary(results['default'], runs)}")
    print(f"{len(variants) * len(args.seeds)} runs in {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
