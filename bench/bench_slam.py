"""SLAM bench: record a drive through the house, replay it with scan matching on and off.

Recording: one robot in world.sim.World (house, worn-TurtleBot3 odometry noise) follows a scripted route
of hand-picked rooms, planned by A* on the true map and driven by pure pursuit on the TRUE pose. That is
the recorder, not the robot: the replay only ever gives the tracker odometry and scans. Each 5 Hz scan
tick stores the odometry pose, the 360 ranges and the true pose in the robot frame (start = (0, 0, 0)).

Replay: agents.slam.PoseTracker on a fresh LogOddsGrid, and odometry alone, against the true poses.
ATE is the position (and heading) error at every scan in the robot frame, with no alignment: both
frames coincide at the start by definition.

Baseline in the same run: a textbook scan-to-scan point-to-point ICP (``reference_icp``: scipy's k-d tree,
Kabsch steps, seeded with the odometry increment) over the same scans. The matcher's time is also given
as a multiple of the baseline's, which holds on a busy or a quiet machine where the milliseconds do not,
and the baseline's chained poses show what plain scan matching without a map gives.

    python bench/bench_slam.py                      # record seed 1 to /tmp, replay, print
    python bench/bench_slam.py --seeds 1 2 3 4 5    # several recordings
    python bench/bench_slam.py --replay run.npz     # replay an existing recording
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from agents.mapping import LogOddsGrid  # noqa: E402
from agents.planner import astar  # noqa: E402
from agents.scanmatch import scan_points  # noqa: E402
from agents.slam import PoseTracker  # noqa: E402
from mapcore.grid import cell_to_world, world_to_cell  # noqa: E402
from mapcore.traversability import clearance_m  # noqa: E402
from mapcore.poses import compose, relative, wrap_angle  # noqa: E402
from world.odometry import OdometryNoise  # noqa: E402
from world.scenario import load_scenario  # noqa: E402
from world.sim import World  # noqa: E402

# The scenario default: a worn TurtleBot3 on a smooth floor (docs/slam.md gives the reasoning).
WORN_TB3 = OdometryNoise()

# Rooms of the house, in visiting order from the start near the source; ends back at the start so the
# run closes a loop. About 60 m.
ROUTE = [(-3.0, 3.0), (-1.0, 4.5), (-4.2, 4.4), (-6.3, 3.0), (-6.3, -3.3), (-6.3, 0.0), (-3.0, 0.4),
         (1.1, 0.3), (1.0, 3.0), (1.2, 4.6), (3.5, 3.0), (6.5, 4.5), (6.5, 1.5), (6.2, -2.5), (6.2, -4.5),
         (6.2, -1.0), (3.5, 0.3), (-3.0, 0.4)]


def plan_route(scn, start_xy, goals, clearance=0.3):
    """A* over the true map, kept off walls; returns world waypoints every 0.1 m."""
    g, m = scn.grid, scn.meta
    cl = clearance_m(g, m)
    cost = np.where(cl >= clearance, 1.0 + 4.0 * np.clip(0.8 - cl, 0.0, None), np.inf)
    pts = []
    cur = world_to_cell(m, *start_xy)
    for goal in goals:
        gc = world_to_cell(m, *goal)
        path = astar(cost, cur, gc)
        if path is None:
            raise RuntimeError(f"no path to {goal}")
        rr = np.array([p[0] for p in path])
        cc = np.array([p[1] for p in path])
        xs, ys = cell_to_world(m, rr, cc)
        pts += list(zip(xs[::2], ys[::2]))
        cur = gc
    return np.array(pts)


def record(path: Path, seed: int = 1, noise: OdometryNoise = WORN_TB3, max_s: float = 900.0) -> Path:
    scn = load_scenario("house", robots=1, seed=seed)
    scn = dataclasses.replace(scn, odometry=noise)
    world = World(scn, seed=seed)
    start = world.robots[1].pose
    wps = plan_route(scn, start[:2], ROUTE)
    k = 0  # index of the waypoint being chased
    t_rec, odo, tru, scans = [], [], [], []
    while world.t < max_s:
        odom, scan = world.sense(1)
        pose = world.robots[1].pose
        if scan is not None:
            t_rec.append(world.t)
            odo.append(odom)
            tru.append(relative(start, pose))
            scans.append(scan)
        # Pure pursuit on the true pose (recorder only): aim 0.35 m ahead along the route.
        while k < len(wps) - 1 and math.hypot(wps[k, 0] - pose[0], wps[k, 1] - pose[1]) < 0.35:
            k += 1
        dx, dy = wps[k, 0] - pose[0], wps[k, 1] - pose[1]
        if k == len(wps) - 1 and math.hypot(dx, dy) < 0.1:
            break
        err = wrap_angle(math.atan2(dy, dx) - pose[2])
        w = max(-1.5, min(1.5, 2.5 * err))
        v = 0.22 * max(0.0, math.cos(err)) ** 4  # slow down to turn in place on sharp corners
        world.step({1: (v, w)})
    np.savez_compressed(path, t=np.array(t_rec), odom=np.array(odo), truth=np.array(tru),
                        scans=np.array(scans, dtype=np.float32), seed=seed,
                        noise=np.array(dataclasses.astuple(noise)), path_m=world.robots[1].path_m,
                        slips=world.odometry[1].slips)
    return path


def ate(est, truth):
    e = np.asarray(est)[:, :2] - np.asarray(truth)[:, :2]
    d = np.hypot(e[:, 0], e[:, 1])
    th = np.degrees(np.abs(np.vectorize(wrap_angle)(np.asarray(est)[:, 2] - np.asarray(truth)[:, 2])))
    return {"rmse_m": float(np.sqrt(np.mean(d * d))), "max_m": float(d.max()),
            "rmse_deg": float(np.sqrt(np.mean(th * th))), "max_deg": float(th.max())}


def reference_icp(src, dst, guess=(0.0, 0.0, 0.0), iters: int = 20, max_pair_m: float = 0.3):
    """Point-to-point ICP (Besl and McKay 1992): the pose (x, y, theta) of ``src``'s frame in ``dst``'s
    that brings the points ``src`` (N, 2) onto ``dst`` (M, 2), from ``guess``. Each iteration pairs every
    moved point with its nearest ``dst`` point (pairs longer than ``max_pair_m`` dropped) and solves the
    rigid fit in closed form (Kabsch). The bench's timing baseline, not part of the robots."""
    from scipy.spatial import cKDTree

    tree = cKDTree(dst)
    x, y, th = (float(v) for v in guess)
    for _ in range(iters):
        c, s = math.cos(th), math.sin(th)
        moved = src @ np.array([[c, s], [-s, c]]) + (x, y)
        d, j = tree.query(moved, distance_upper_bound=max_pair_m)
        ok = np.isfinite(d)
        if ok.sum() < 3:
            break
        a, b = src[ok], dst[j[ok]]
        ma, mb = a.mean(axis=0), b.mean(axis=0)
        h = (a - ma).T @ (b - mb)
        th_new = math.atan2(h[0, 1] - h[1, 0], h[0, 0] + h[1, 1])
        c, s = math.cos(th_new), math.sin(th_new)
        t = mb - np.array([[c, -s], [s, c]]) @ ma
        done = abs(th_new - th) < 1e-6 and math.hypot(t[0] - x, t[1] - y) < 1e-6
        x, y, th = float(t[0]), float(t[1]), th_new
        if done:
            break
    return x, y, th


def replay_reference(odom, scans):
    """Chain ``reference_icp`` scan to scan; returns (poses (N, 3), wall ms per scan, CPU ms per scan)."""
    poses, times, cpu = [tuple(odom[0])], [], []
    prev = scan_points(scans[0])[0]
    for k in range(1, len(odom)):
        pts = scan_points(scans[k])[0]
        t0, c0 = time.perf_counter(), time.process_time()
        step = reference_icp(pts, prev, relative(odom[k - 1], odom[k])) if len(pts) >= 3 and len(prev) >= 3 \
            else relative(odom[k - 1], odom[k])
        times.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.process_time() - c0) * 1e3)
        poses.append(compose(poses[-1], step))
        prev = pts
    return np.array(poses), np.array(times), np.array(cpu)


def replay(path: Path, verbose: bool = True) -> dict:
    d = np.load(path)
    odom, truth, scans = d["odom"], d["truth"], d["scans"]
    tracker = PoseTracker(LogOddsGrid())
    est = np.array([tracker.update(o, s) for o, s in zip(odom, scans)])
    a_odo, a_slam = ate(odom, truth), ate(est, truth)
    mt = np.array(tracker.times["match_ms"])
    ct = np.array(tracker.times["match_cpu_ms"])
    ut = np.array(tracker.times["update_ms"])
    ref_poses, rt, rc = replay_reference(odom, scans)
    a_ref = ate(ref_poses, truth)
    out = {"file": str(path), "scans": len(odom), "path_m": float(d["path_m"]), "slips": int(d["slips"]),
           "odom": a_odo, "slam": a_slam, "ratio": a_odo["rmse_m"] / max(a_slam["rmse_m"], 1e-9),
           "match_median_ms": float(np.median(mt)), "match_p95_ms": float(np.percentile(mt, 95)),
           "match_cpu_median_ms": float(np.median(ct)), "match_cpu_p95_ms": float(np.percentile(ct, 95)),
           "update_median_ms": float(np.median(ut)), "update_p95_ms": float(np.percentile(ut, 95)),
           "reference": a_ref, "reference_median_ms": float(np.median(rt)),
           "match_over_reference": float(np.median(mt)) / max(float(np.median(rt)), 1e-9),
           "match_over_reference_cpu": float(np.median(ct)) / max(float(np.median(rc)), 1e-9),
           "stats": tracker.stats}
    if verbose:
        print(f"{path.name}: {out['scans']} scans, {out['path_m']:.1f} m driven, {out['slips']} wheel slips")
        print(f"  matcher time per scan: median {out['match_median_ms']:.2f} ms, p95 {out['match_p95_ms']:.2f} ms wall;"
              f" CPU median {out['match_cpu_median_ms']:.2f} ms, p95 {out['match_cpu_p95_ms']:.2f} ms")
        print(f"  "
              f"whole tracker update incl. field + map insertion: median {out['update_median_ms']:.2f} ms,"
              f" p95 {out['update_p95_ms']:.2f} ms wall")
        print(f"  ATE odometry only: RMSE {a_odo['rmse_m']:.3f} m / {a_odo['rmse_deg']:.2f} deg,"
              f" max {a_odo['max_m']:.3f} m / {a_odo['max_deg']:.2f} deg")
        print(f"  ATE SLAM:          RMSE {a_slam['rmse_m']:.3f} m / {a_slam['rmse_deg']:.2f} deg,"
              f" max {a_slam['max_m']:.3f} m / {a_slam['max_deg']:.2f} deg")
        print(f"  odometry / SLAM RMSE ratio: {out['ratio']:.1f}x")
        print(f"  baseline, scan-to-scan point-to-point ICP: median {out['reference_median_ms']:.2f} ms per scan,"
              f" ATE RMSE {a_ref['rmse_m']:.3f} m / max {a_ref['max_m']:.3f} m;"
              f" matcher time / baseline time: {out['match_over_reference']:.2f} wall,"
              f" {out['match_over_reference_cpu']:.2f} CPU")
        st = {k: v for k, v in tracker.stats.items() if not k.endswith("_ms")}
        print(f"  gate: {st}")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1])
    ap.add_argument("--out", default="/tmp", help="directory (or .npz file for one seed) for recordings")
    ap.add_argument("--replay", nargs="*", default=None, help="replay these .npz files, record nothing")
    args = ap.parse_args(argv)
    if args.replay:
        files = [Path(p) for p in args.replay]
    else:
        files = []
        for s in args.seeds:
            out = Path(args.out)
            f = out if out.suffix == ".npz" and len(args.seeds) == 1 else out / f"bench_slam_seed{s}.npz"
            t0 = time.perf_counter()
            record(f, seed=s)
            print(f"recorded {f} in {time.perf_counter() - t0:.1f} s")
            files.append(f)
    results = [replay(f) for f in files]
    if len(results) > 1:
        def col(k, sub):
            return np.array([r[k][sub] for r in results])
        print("summary over", len(results), "runs (mean, worst):")
        for name in ("odom", "slam"):
            print(f"  {name:5s} RMSE {col(name, 'rmse_m').mean():.3f} / {col(name, 'rmse_m').max():.3f} m,"
                  f" max {col(name, 'max_m').mean():.3f} / {col(name, 'max_m').max():.3f} m")
        allm = np.array([r["match_median_ms"] for r in results])
        allc = np.array([r["match_cpu_median_ms"] for r in results])
        print(f"  matcher median per run: wall {np.round(allm, 2).tolist()} ms, CPU {np.round(allc, 2).tolist()} ms")
        allr = np.array([r["match_over_reference"] for r in results])
        print(f"  matcher time / baseline ICP time per run: {np.round(allr, 2).tolist()}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
