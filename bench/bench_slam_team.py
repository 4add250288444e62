"""Team SLAM bench: record every robot's odometry and scans in a whole exploration run, replay variants.

The single-robot bench (bench_slam.py) drives one scripted route through the house. The office's map
quality, though, is decided by long multi-robot explorations: hundreds of metres per robot, teammates in
the scans, rooms entered once through a door. This bench records such a run in process (the same World,
Station and Robot logic as ``relaymap run``, stepped without Zenoh, relaymap/inprocess.py) and stores, for each
robot, what its tracker was given at every scan (odometry pose and the scan with teammates masked) and,
for the evaluation only, the true pose in the robot's frame.

Replaying the recording gives the tracker exactly the inputs it had in the run: the default tracker
reproduces the run's ATE to the millimetre. The path does not depend on the variant (the robots drove
it with the default tracker), so variants are compared on the same data in one process:

    python bench/bench_slam_team.py --scenario office --robots 3 --range 4 --seed 1 --out /tmp/office1.npz
    python bench/bench_slam_team.py --replay /tmp/office1.npz --variant insert_dist=0.2 --variant hold_after_m=0.5
    python bench/bench_slam_team.py --replay /tmp/office1.npz /tmp/office2.npz /tmp/house1.npz \
        --variant match.jump_min_support=30

A variant is ``key=value[,key=value]`` of ``SlamConfig`` fields (``match.NAME`` for its MatchParams);
the default is ``SlamConfig()``, what every robot runs. The run's teammate fixes are replayed as the
shifts they made, so ``mate_fix`` changes nothing in a replay (bench_slam_seeds.py runs it in closed loop).

For each robot and variant it prints the ATE (RMSE / max), odometry alone (the baseline, as a ratio),
the occupied / free precision of the robot's own map and of the merge of all of them at the true start
poses (world.evaluate.map_quality), and the matcher's median time per scan. With several recordings
it also prints, per variant, the paired difference to the default over all of them: a closed-loop run
drives its own path and single runs swing by several hundredths; paired replays over many recorded
paths remove that spread, though not the variant's effect on the path (docs/slam.md, "Tools").
"""
from __future__ import annotations

import argparse
import ast
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from agents.mapping import LogOddsGrid  # noqa: E402
from bench_slam import ate  # noqa: E402
from agents.scanmatch import MatchParams  # noqa: E402
from agents.slam import PoseTracker, SlamConfig  # noqa: E402
from central.merge import merge_known  # noqa: E402
from mapcore.poses import relative  # noqa: E402
from world import evaluate  # noqa: E402
from world.scenario import load_scenario  # noqa: E402


def record(path: Path, scenario: str, robots: int, range_m: float, seed: int, until_s: float | None) -> Path:
    """Run the scenario in process and store every robot's tracker inputs and true poses in ``path``."""
    from relaymap.inprocess import InProcessRun

    sc = load_scenario(scenario, robots=robots, range_m=range_m, seed=seed)
    h = InProcessRun(sc, seed)
    start = {i: r.pose for i, r in h.world.robots.items()}
    rec = {i: {"odom": [], "ranges": [], "truth": [], "t": [], "est": [], "fixes": []} for i in h.robots}
    for i, robot in h.robots.items():
        def fix(pose, gain, _fix=robot.tracker.fix_along_weak, _tracker=robot.tracker, _i=i):
            # a teammate fix after the scan's update: replayed as the same shift, an input like the scan
            before = _tracker.pose
            rec[_i]["fixes"].append((len(rec[_i]["est"]) - 1, pose[0] - before[0], pose[1] - before[1], gain))
            _fix(pose, gain)
        robot.tracker.fix_along_weak = fix
        def update(odom, ranges, _update=robot.tracker.update, _i=i):
            r = rec[_i]
            r["odom"].append(tuple(odom))
            r["ranges"].append(np.asarray(ranges, np.float32))
            r["truth"].append(relative(start[_i], h.world.robots[_i].pose))
            r["t"].append(h.world.t)
            est = _update(odom, ranges)
            r["est"].append(tuple(est))
            return est
        robot.tracker.update = update
    h.run(until_s)
    arrays = {"scenario": scenario, "seed": seed, "range_m": range_m, "range_max": sc.lidar.range_max,
              "radius": sc.robot.radius, "ids": np.array(sorted(rec))}
    for i, r in rec.items():
        arrays[f"r{i}_odom"] = np.array(r["odom"])
        arrays[f"r{i}_ranges"] = np.array(r["ranges"], dtype=np.float32)
        arrays[f"r{i}_truth"] = np.array(r["truth"])
        arrays[f"r{i}_t"] = np.array(r["t"])
        arrays[f"r{i}_start"] = np.array(start[i])
        arrays[f"r{i}_est"] = np.array(r["est"])  # what the tracker returned in the run
        arrays[f"r{i}_fixes"] = np.array(r["fixes"], dtype=np.float64).reshape(-1, 4)  # (scan, dx, dy, gain)
    np.savez_compressed(path, **arrays)
    return path


def recorded_fixes(d, robot: int) -> dict:
    """The run's teammate fixes of ``robot`` by scan index: {k: [(dx, dy, gain), ...]}."""
    out: dict = {}
    key = f"r{robot}_fixes"
    for k, dx, dy, gain in (d[key] if key in d else ()):
        out.setdefault(int(k), []).append((float(dx), float(dy), float(gain)))
    return out


def apply_fixes(tracker, fixes) -> None:
    """Replay teammate fixes after a scan's update as the shifts they made in the run (the beacons that
    caused them are not recorded)."""
    for dx, dy, gain in fixes:
        x, y, th = tracker.pose
        tracker.fix_along_weak((x + dx, y + dy, th), gain)


def variant_config(base: SlamConfig, variant: dict) -> SlamConfig:
    """``base`` with a variant's keys (``_parse_variant``): ``match.NAME`` set fields of its MatchParams,
    the others its own fields."""
    match = {k[len("match."):]: v for k, v in variant.items() if k.startswith("match.")}
    own = {k: v for k, v in variant.items() if not k.startswith("match.")}
    return dataclasses.replace(base, **own, match=dataclasses.replace(base.match, **match))


def replay(path: Path, variant: dict) -> dict:
    """Every robot's stream through a fresh tracker, the robots' configuration with ``variant``
    (``variant_config``); ATE and map quality."""
    d = np.load(path)
    sc = load_scenario(str(d["scenario"]))
    rmax, radius = float(d["range_max"]), float(d["radius"])
    out: dict = {"robots": {}}
    maps = []
    for i in d["ids"]:
        grid = LogOddsGrid()
        tracker = PoseTracker(grid, variant_config(SlamConfig(range_max=rmax), variant))
        est, final = [], []  # what update returned (as recorded), and the estimate after teammate fixes
        fixes = recorded_fixes(d, i)
        for k, (o, r) in enumerate(zip(d[f"r{i}_odom"], d[f"r{i}_ranges"])):
            p = tracker.update(tuple(o), r)
            est.append(p)
            apply_fixes(tracker, fixes.get(k, ()))
            p = tracker.pose
            final.append(p)
            grid.clear_disc(p[0], p[1], radius)  # as the robot does after every update
        truth, odom = d[f"r{i}_truth"], d[f"r{i}_odom"]
        start = tuple(d[f"r{i}_start"])
        own = (grid.to_grid(), grid.meta, start)
        maps.append(own)
        q = evaluate.map_quality(*merge_known([own]), sc.grid, sc.meta)
        a, a_odo = ate(final, truth), ate(odom, truth)
        rmse, mx, o_rmse, o_max = a["rmse_m"], a["max_m"], a_odo["rmse_m"], a_odo["max_m"]
        # With the default tracker the replay must give the run's estimates exactly (same inputs, and
        # nothing in the tracker depends on wall-clock time).
        same = (float(np.abs(np.asarray(est) - d[f"r{i}_est"]).max())
                if f"r{i}_est" in d and len(d[f"r{i}_est"]) == len(est) else None)
        out["robots"][int(i)] = {"scans": len(est), "rmse_m": rmse, "max_m": mx, "odom_rmse_m": o_rmse,
                                 "max_diff_from_run": same,
                                 "odom_max_m": o_max, "occupied_precision": q["occupied_precision"],
                                 "free_precision": q["free_precision"],
                                 "match_median_ms": float(np.median(tracker.times["match_ms"]))}
    out["merged"] = evaluate.map_quality(*merge_known(maps), sc.grid, sc.meta)
    return out


def _parse_variant(text: str) -> dict:
    """``key=value,key=value`` of SlamConfig fields (``match.NAME`` for MatchParams fields); values are
    Python literals."""
    kw = {}
    for part in filter(None, text.split(",")):
        if "=" not in part:
            raise SystemExit(f"--variant: '{part}' is not key=value")
        k, v = part.split("=", 1)
        try:
            kw[k.strip()] = ast.literal_eval(v.strip())
        except (ValueError, SyntaxError):
            raise SystemExit(f"--variant: value of '{k.strip()}' is not a Python literal: {v!r}") from None
    own = {f.name for f in dataclasses.fields(SlamConfig)} - {"match"}
    match = {f.name for f in dataclasses.fields(MatchParams)}
    for k in kw:
        known = k[len("match."):] in match if k.startswith("match.") else k in own
        if not known:
            raise SystemExit(f"--variant: '{k}' is neither a SlamConfig field nor match.<MatchParams field>")
    return kw


def paired_summary(results: dict, paths: list) -> list[str]:
    """Per variant, its merged occupied precision minus the default's on the same recordings (paired: the
    same paths, so the path-to-path spread of single runs cancels): mean, minimum and wins."""
    lines = []
    for name, by_path in results.items():
        d = [by_path[p]["merged"]["occupied_precision"] - results["default"][p]["merged"]["occupied_precision"]
             for p in paths]
        worst = max(max(r["rmse_m"] for r in by_path[p]["robots"].values()) for p in paths)
        wins = sum(x > 0.002 for x in d)
        losses = sum(x < -0.002 for x in d)
        lines.append(f"{name}: merged occupied precision {np.mean(d):+.4f} on average against the default"
                     f" (min {min(d):+.4f}; better on {wins}, worse on {losses} of {len(d)} recordings);"
                     f" worst robot ATE RMSE {worst:.3f} m")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="office")
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--range", type=float, default=4.0, dest="range_m")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--until", type=float, default=None, help="sim seconds to record (default: the whole run)")
    ap.add_argument("--out", default=None, help="recording to write (default /tmp/team_SCENARIO_seedN.npz)")
    ap.add_argument("--replay", nargs="+", default=None,
                    help="replay these recordings (several: each variant against the default on every one,"
                         " paired), record nothing")
    ap.add_argument("--variant", action="append", default=[],
                    help="SlamConfig fields key=value[,key=value] (match.NAME=value for MatchParams);"
                         " replayed after the default")
    ap.add_argument("--json", action="store_true", help="print the results as one JSON object")
    args = ap.parse_args(argv)
    variants = [("default", {})] + [(v, _parse_variant(v)) for v in args.variant]
    if args.replay:
        paths = [Path(p) for p in args.replay]
    else:
        path = Path(args.out or f"/tmp/team_{args.scenario}_seed{args.seed}.npz")
        t0 = time.perf_counter()
        record(path, args.scenario, args.robots, args.range_m, args.seed, args.until)
        print(f"recorded {path} in {time.perf_counter() - t0:.0f} s")
        paths = [path]
    results: dict = {name: {} for name, _ in variants}
    for path in paths:
        for name, kw in variants:
            t0 = time.perf_counter()
            res = replay(path, kw)
            res["wall_s"] = time.perf_counter() - t0
            results[name][path] = res
            if args.json:
                continue
            print(f"{path.name} variant {name}: merged map occupied / free precision "
                  f"{res['merged']['occupied_precision']} / {res['merged']['free_precision']} ({res['wall_s']:.0f} s)")
            for i, r in res["robots"].items():
                ratio = r["odom_rmse_m"] / max(r["rmse_m"], 1e-9)
                print(f"  robot {i}: {r['scans']} scans, ATE {r['rmse_m']:.3f} / {r['max_m']:.3f} m"
                      f" (odometry {r['odom_rmse_m']:.2f} / {r['odom_max_m']:.2f} m, {ratio:.0f}x),"
                      f" own map {r['occupied_precision']} / {r['free_precision']},"
                      f" matcher median {r['match_median_ms']:.2f} ms")
    if args.json:
        print(json.dumps({name: {str(p): r for p, r in by.items()} for name, by in results.items()}, default=float))
    elif len(variants) > 1:
        for line in paired_summary(results, paths):
            print(line)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
