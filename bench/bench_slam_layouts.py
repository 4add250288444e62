"""SLAM over layouts nobody tuned for: generated houses and offices and the built-in maps, in closed loop.

Each layout (scenarios/generate_layouts.py: houses and offices by seed; plus the built-in ``house`` and
``office``) runs as a whole exploration in process (relaymap/inprocess.py: the World, Station and Robot
logic of ``relaymap run``, with the same figures), 3 robots at 4 m by default. With ``--variant`` (as in
bench_slam_seeds.py: ``SlamConfig`` fields, ``match.NAME`` for MatchParams) every layout also runs with
the robots' trackers built with the variant, and the bench prints the paired difference against the
default of the same invocation, layout by layout and over all of them.

Per layout and variant it prints the completion, the merged map's occupied and free precision, each
robot's ATE (RMSE and max), and the tracker's CPU per scan as a ratio against a plain ICP baseline
measured in the same run: on every scan, after the robot's tracker has taken it, the scan is also
matched onto the same robot's previous scan by textbook point-to-point ICP seeded with the odometry
increment (bench_slam.reference_icp: scipy k-d tree, Kabsch steps, up to 20 iterations, the baseline of
bench_slam.py), and its result thrown away. Both are process CPU time over the same scans in the same
process, so the ratio holds on a busy machine where milliseconds do not. The tracker's time is its
whole update (prediction, matching, the gate, map insertion and the match field's rebuilds); the
robot's CPU per sim second (its whole tick: SLAM, planning, radio) is given too.

Results go to a JSON file after every run (``--results``); ``--resume`` keeps the runs it already
holds, so an interrupted sweep goes on where it stopped.

    python bench/bench_slam_layouts.py --jobs 2                         # 10 houses + 10 offices + house, office
    python bench/bench_slam_layouts.py --kinds office --layouts 1-4 --builtin office --until 600 \\
        --variant match.jump_min_support=30 --results runs/layouts.json --resume
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
for p in (ROOT, ROOT / "bench"):
    if str(p) not in sys.path:
        sys.path.insert(0, str(p))

from bench_slam import reference_icp  # noqa: E402
from bench_slam_seeds import seed_summary, tracker_variant  # noqa: E402
from bench_slam_team import _parse_variant  # noqa: E402

BUILTIN = ("house", "office")
# Issue 22's acceptance targets for the merged map and the robots' ATE.
TARGETS = {"occupied_min": 0.95, "free_min": 0.99, "ate_rmse_mean_m": 0.03, "ate_rmse_worst_m": 0.05,
           "ate_max_m": 0.15}


def layout_ids(kinds, layouts, builtin) -> list[str]:
    """``kind:seed`` for every generated layout asked for, then the built-in names."""
    return [f"{k}:{s}" for k in kinds for s in layouts] + list(builtin)


def scenario_path(layout: str) -> str:
    """What load_scenario takes for a layout id: a generated layout's file (written to the layout cache),
    or the built-in name."""
    if ":" not in layout:
        return layout
    from scenarios.generate_layouts import layout_path

    kind, seed = layout.split(":")
    return str(layout_path(kind, int(seed)))


def _parse_ids(text: str) -> list[int]:
    """``1-10`` or ``1,3,5`` or ``4``."""
    out = []
    for part in filter(None, text.split(",")):
        lo, _, hi = part.partition("-")
        out += list(range(int(lo), int(hi or lo) + 1))
    return out


class CpuMeter:
    """Wraps a robot's tracker: CPU time of each update and of the plain ICP baseline on the same scan."""

    def __init__(self, tracker):
        from agents.scan_geometry import scan_points
        from mapcore.poses import relative

        self.tracker_s = 0.0
        self.icp_s = 0.0
        self.scans = 0
        self._prev = None   # (odometry pose, scan points) of the previous scan
        update = tracker.update

        def timed_update(odom, ranges):
            c0 = time.process_time()
            est = update(odom, ranges)
            c1 = time.process_time()
            pts = scan_points(ranges)[0]
            if self._prev is not None and len(pts) >= 3 and len(self._prev[1]) >= 3:
                reference_icp(pts, self._prev[1], relative(self._prev[0], odom))
            c2 = time.process_time()
            self._prev = (tuple(odom), pts)
            self.tracker_s += c1 - c0
            self.icp_s += c2 - c1
            self.scans += 1
            return est

        tracker.update = timed_update


def run_layout(layout: str, robots: int, range_m: float, seed: int, variant: dict, until_s: float | None) -> dict:
    """One in-process run of ``layout`` with every robot's tracker built with ``variant``; its figures."""
    from relaymap.inprocess import InProcessRun
    from world.scenario import load_scenario

    t0 = time.monotonic()
    with tracker_variant(variant):
        sc = load_scenario(scenario_path(layout), robots=robots, range_m=range_m, seed=seed)
        run = InProcessRun(sc, seed)
        meters = {i: CpuMeter(r.tracker) for i, r in run.robots.items()}
        step_s = {i: 0.0 for i in run.robots}
        for i, robot in run.robots.items():
            def timed_step(inp, _step=robot.step, _i=i):
                c0 = time.process_time()
                out = _step(inp)
                step_s[_i] += time.process_time() - c0
                return out
            robot.step = timed_step
        res = run.run(until_s)
    sim_s = res["sim_time_s"] or 0.0
    tracker_s = sum(mt.tracker_s for mt in meters.values())
    icp_s = sum(mt.icp_s for mt in meters.values())
    scans = sum(mt.scans for mt in meters.values())
    return {
        "layout": layout, "name": sc.name, "seed": seed, "robots": robots,
        "completion_pct": res["completion_pct"],
        "occupied_precision": res["map_quality"]["occupied_precision"],
        "free_precision": res["map_quality"]["free_precision"],
        "ate": {str(i): {"rmse_m": a["rmse_m"], "max_m": a["max_m"]} for i, a in sorted(res["ate"].items())},
        "worst_ate_rmse_m": max((a["rmse_m"] or 0.0) for a in res["ate"].values()),
        "worst_ate_max_m": max((a["max_m"] or 0.0) for a in res["ate"].values()),
        "scans": scans,
        "tracker_cpu_ms_per_scan": 1e3 * tracker_s / max(scans, 1),
        "icp_cpu_ms_per_scan": 1e3 * icp_s / max(scans, 1),
        "cpu_over_icp": tracker_s / icp_s if icp_s > 0 else None,
        "robot_cpu_s_per_sim_s": sum(step_s.values()) / len(step_s) / sim_s if sim_s > 0 else None,
        "sim_time_s": sim_s, "end_reason": res.get("end_reason"),
        "wall_s": round(time.monotonic() - t0, 1),
    }


# ------------------------------------------------------------------------------------- the report
def _f(v, fmt=".4f") -> str:
    return "-" if v is None else format(v, fmt)


def layout_line(r: dict, base: dict | None = None) -> str:
    """One run: completion, map, ATE per robot, CPU; with ``base`` (the default's run of the same layout
    and seed) the paired differences."""
    ate = ", ".join(f"r{i} {_f(a['rmse_m'], '.3f')}/{_f(a['max_m'], '.3f')}" for i, a in r["ate"].items())
    line = (f"completion {_f(r['completion_pct'], '.1f')} %, occupied / free precision "
            f"{_f(r['occupied_precision'])} / {_f(r['free_precision'])}, ATE RMSE/max m {ate}; tracker "
            f"{r['tracker_cpu_ms_per_scan']:.2f} ms CPU per scan = {_f(r['cpu_over_icp'], '.2f')}x plain ICP "
            f"({r['icp_cpu_ms_per_scan']:.2f} ms), robot {_f(r['robot_cpu_s_per_sim_s'], '.3f')} CPU s per sim s"
            f" ({r['sim_time_s']:.0f} sim s, {r['wall_s']:.0f} s)")
    if base is not None:
        def d(k):
            return (r[k] or 0.0) - (base[k] or 0.0)
        cpu = r["tracker_cpu_ms_per_scan"] / max(base["tracker_cpu_ms_per_scan"], 1e-9)
        line += (f"\n      against the default: occupied {d('occupied_precision'):+.4f},"
                 f" free {d('free_precision'):+.4f},"
                 f" worst ATE RMSE {d('worst_ate_rmse_m'):+.3f} m, max {d('worst_ate_max_m'):+.3f} m,"
                 f" completion {d('completion_pct'):+.1f} %, tracker CPU per scan {cpu:.2f}x")
    return line


def variant_summary(runs: list) -> str:
    """Over a variant's runs: the map and ATE figures against issue 22's targets, and the CPU ratio."""
    occ = [r["occupied_precision"] or 0.0 for r in runs]
    free = [r["free_precision"] or 0.0 for r in runs]
    rmse = [a["rmse_m"] or 0.0 for r in runs for a in r["ate"].values()]
    mx = [a["max_m"] or 0.0 for r in runs for a in r["ate"].values()]
    tracker = sum(r["tracker_cpu_ms_per_scan"] * r["scans"] for r in runs)
    icp = sum(r["icp_cpu_ms_per_scan"] * r["scans"] for r in runs)
    t = TARGETS
    occ_ok, free_ok = sum(q >= t["occupied_min"] for q in occ), sum(q >= t["free_min"] for q in free)
    return (f"occupied precision mean {np.mean(occ):.4f}, min {min(occ):.4f} ({occ_ok} of {len(occ)} runs"
            f" >= {t['occupied_min']}); free min {min(free):.4f} ({free_ok} >= {t['free_min']});"
            f" robot ATE RMSE mean {np.mean(rmse):.3f} m (target <= {t['ate_rmse_mean_m']}),"
            f" worst {max(rmse):.3f} m (<= {t['ate_rmse_worst_m']}), max {max(mx):.3f} m (<= {t['ate_max_m']});"
            f" tracker CPU {tracker / max(icp, 1e-9):.2f}x plain ICP over all scans")


def report(results: dict, ids: list, seeds: list, variants: list) -> list[str]:
    """The printed report of ``results`` ({key: run}), layout by layout, then per variant."""
    lines = []
    for layout in ids:
        for seed in seeds:
            base = results.get(run_key("default", layout, seed))
            name = (base or {}).get("name", layout)
            lines.append(f"{name} (seed {seed}):")
            for v, _ in variants:
                r = results.get(run_key(v, layout, seed))
                if r is None:
                    lines.append(f"  {v}: not run")
                    continue
                lines.append(f"  {v}: {layout_line(r, base if v != 'default' and base else None)}")
    for v, _ in variants:
        runs = [results[k] for layout in ids for seed in seeds if (k := run_key(v, layout, seed)) in results]
        if not runs:
            continue
        lines.append(f"{v} over {len(runs)} runs: {variant_summary(runs)}")
        if v == "default":
            continue
        pairs = [(results[run_key("default", layout, s)], results[run_key(v, layout, s)]) for layout in ids
                 for s in seeds if run_key("default", layout, s) in results and run_key(v, layout, s) in results]
        if not pairs:
            continue
        base, runs = [b for b, _ in pairs], [r for _, r in pairs]
        lines.append(f"  paired occupied precision: {seed_summary(base, runs, unit='runs')}")
        free = seed_summary(base, runs, "free_precision", unit="runs", tie=0.0005)
        lines.append(f"  paired free precision: {free}")
        ate = seed_summary(base, runs, "worst_ate_rmse_m", unit="runs", tie=0.002)
        lines.append(f"  paired worst robot ATE RMSE: {ate}")
        cpu = sum(r["tracker_cpu_ms_per_scan"] * r["scans"] for r in runs) / sum(r["scans"] for r in runs)
        cpu0 = sum(b["tracker_cpu_ms_per_scan"] * b["scans"] for b in base) / sum(b["scans"] for b in base)
        step = [r["robot_cpu_s_per_sim_s"] / b["robot_cpu_s_per_sim_s"] for b, r in pairs
                if r["robot_cpu_s_per_sim_s"] and b["robot_cpu_s_per_sim_s"]]
        lines.append(f"  tracker CPU per scan {cpu / cpu0:.2f}x the default's; robot CPU per sim second"
                     f" {np.mean(step):.2f}x on average (issue 22: at most 1.3x)")
    return lines


# ------------------------------------------------------------------------------------ the sweep
def run_key(variant: str, layout: str, seed: int) -> str:
    return f"{variant}|{layout}|{seed}"


def _save(path: Path, doc: dict) -> None:
    """Write the results file by rename, so an interrupted write leaves the previous one whole."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(doc, indent=1), encoding="utf-8")
    os.replace(tmp, path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--kinds", nargs="*", default=["house", "office"], choices=["house", "office"],
                    help="kinds of generated layout (none: only the built-in maps)")
    ap.add_argument("--layouts", default="1-10", help="generated layout seeds of each kind: 1-10, 1,4,7")
    ap.add_argument("--builtin", nargs="*", default=list(BUILTIN), choices=BUILTIN,
                    help="built-in maps to run too (none: only generated ones)")
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--range", type=float, default=4.0, dest="range_m")
    ap.add_argument("--seeds", type=int, nargs="+", default=[1], help="run seeds of every layout")
    ap.add_argument("--until", type=float, default=None, help="sim seconds per run (default: to the end)")
    ap.add_argument("--variant", action="append", default=[],
                    help="as in bench_slam_seeds.py: SlamConfig fields key=value[,key=value], match.NAME for"
                         " MatchParams fields; every layout runs with it too, paired with the default")
    ap.add_argument("--jobs", type=int, default=1, help="runs at a time (one core each)")
    ap.add_argument("--results", default="runs/bench_slam_layouts.json", help="results file, written after every run")
    ap.add_argument("--resume", action="store_true", help="keep the runs the results file already holds")
    args = ap.parse_args(argv)
    variants = [("default", {})] + [(v, _parse_variant(v)) for v in args.variant]
    ids = layout_ids(args.kinds, _parse_ids(args.layouts) if args.kinds else [], args.builtin)
    if not ids:
        raise SystemExit("no layouts: give --kinds or --builtin")
    settings = {"robots": args.robots, "range_m": args.range_m, "until_s": args.until}
    path = Path(args.results)
    results: dict = {}
    if args.resume and path.is_file():
        doc = json.loads(path.read_text(encoding="utf-8"))
        if doc.get("settings") != settings:
            raise SystemExit(f"{path} holds runs with {doc.get('settings')}, not {settings}: resume with those"
                             f" or give another --results")
        results = doc["runs"]
    todo = [(v, kw, layout, s) for v, kw in variants for layout in ids for s in args.seeds
            if run_key(v, layout, s) not in results]
    print(f"{len(ids)} layouts x {len(args.seeds)} seeds x {len(variants)} variants: {len(todo)} runs to do,"
          f" {len(ids) * len(args.seeds) * len(variants) - len(todo)} kept from {path}" if args.resume else
          f"{len(ids)} layouts x {len(args.seeds)} seeds x {len(variants)} variants: {len(todo)} runs", flush=True)
    t0 = time.perf_counter()
    if todo:
        # the layout files are written once here, not by every worker at once
        for layout in ids:
            scenario_path(layout)
        with ProcessPoolExecutor(max_workers=max(1, args.jobs)) as pool:
            futures = {pool.submit(run_layout, layout, args.robots, args.range_m, s, kw, args.until):
                       run_key(v, layout, s) for v, kw, layout, s in todo}
            for k, fut in enumerate(as_completed(futures), 1):
                key = futures[fut]
                results[key] = fut.result()
                _save(path, {"settings": settings, "runs": results})
                r = results[key]
                print(f"run {k}/{len(todo)} done: {key} occupied {_f(r['occupied_precision'])},"
                      f" worst ATE {r['worst_ate_rmse_m']:.3f} m ({r['wall_s']:.0f} s)", flush=True)
    for line in report(results, ids, args.seeds, variants):
        print(line)
    print(f"{len(todo)} runs in {time.perf_counter() - t0:.0f} s; results in {path}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
