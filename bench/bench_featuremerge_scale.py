"""Benchmark: feature merging at team scale (issue 21 part 5), with the algorithm before it as the baseline
measured in the same run.

Run: ``python bench/bench_featuremerge_scale.py [--maps 30] [--scenario office] [--seed 1]
[--baseline-pairs 4] [--check-fresh]``.

Input: ``--maps`` robot-sized crops (square windows of 6 to 10 m, centres uniform over the map's known
extent) of a built-in scenario's ground-truth map, each in its own robot frame (a random start pose:
rotation uniform, within 2 m of the window centre, origin off the lattice), the true transforms kept to check against.
Robot 1 is the anchor, so the truth is inv(P1) P_k. Times are CPU seconds (time.process_time), since
the machine is shared; wall seconds are printed beside them.

Prints:
1. the fresh merge of all maps (no cache) and how many pairs it matched: the median of ``--repeat``
   merges, each with an empty cache, after a first one that also pays the process's one-time set-up
   (printed beside it); against the baseline (the
   branch point's central/featuremerge.py, which matches every pair): the baseline is timed on
   ``--baseline-pairs`` random pairs and extrapolated to all n (n - 1) / 2 pairs (a full run takes
   minutes);
2. a re-merge where 4 of the maps have grown (the window 1 m wider: new content, so they miss the cache)
   with the previous transforms, and one with nothing changed;
3. the 4-map office merge of bench/bench_merge.py: fresh, and re-merged with the previous transforms
   after every map has grown (all four changed), each against the baseline on the same input.
With ``--prev`` (the default), 1 to 3 are also timed with the code at PREV_COMMIT (the first
incremental version) in the same run, printed as ratios previous / new.
Every merge is checked: a placed map more than 0.10 m / 2 degrees off the truth fails it (exit status
1), printed as a WRONG MERGE beyond 0.5 m / 5 degrees and as "over tolerance" below; unplaced maps
are counted (never guessed) and listed.
"""
from __future__ import annotations

import argparse
import importlib.util
import itertools
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.common import frac_box, invert, known_box, quadrant_maps, robot_map, transform_error  # noqa: E402
from central import featuremerge  # noqa: E402
from central.merge import merge_known  # noqa: E402
from mapcore.mapio import load_map  # noqa: E402
from mapcore.poses import compose  # noqa: E402

TOL_M, TOL_DEG = 0.10, 2.0
BASE_COMMIT = "8bccea8"           # main when issue 21 part 5 began
PREV_COMMIT = "8d0767a"           # the first incremental version (pairs while they join components)


def team_maps(wgrid, wmeta, n, seed, grow=0.0, only=None):
    """(maps, poses): n crops of 6-10 m windows of the world map, each in its robot's frame. ``grow``
    widens the windows of the robots in ``only`` (all if None) by that many metres on each side."""
    rng = np.random.default_rng(seed)
    x0, y0, x1, y1 = known_box(wgrid, wmeta)
    maps, poses = {}, {}
    for rid in range(1, n + 1):
        half = rng.uniform(3.0, 5.0)
        cx, cy = rng.uniform(x0 + 2.0, x1 - 2.0), rng.uniform(y0 + 2.0, y1 - 2.0)
        pose = (cx + rng.uniform(-2, 2), cy + rng.uniform(-2, 2), rng.uniform(-math.pi, math.pi))
        off = (rng.uniform(0, 0.05), rng.uniform(0, 0.05))
        g = grow if only is None or rid in only else 0.0
        box = (cx - half - g, cy - half - g, cx + half + g, cy + half + g)
        maps[rid] = robot_map(wgrid, wmeta, box, pose, origin=off)
        poses[rid] = pose
    return maps, poses


def baseline_module(commit=BASE_COMMIT):
    """The feature merge as it was at ``commit``, loaded from git as its own module."""
    src = subprocess.run(["git", "show", f"{commit}:central/featuremerge.py"], cwd=ROOT,
                         capture_output=True, text=True, check=True).stdout
    if "from mapcore.registration import" in src:
        # with the ICP of its own commit, so that the comparison is of the whole merge (and the point-to-
        # point icp it imports is gone from mapcore.registration since)
        reg = subprocess.run(["git", "show", f"{commit}:mapcore/registration.py"], cwd=ROOT,
                             capture_output=True, text=True, check=True).stdout
        rpath = Path("/tmp") / f"registration_{commit}.py"
        rpath.write_text(reg)
        rspec = importlib.util.spec_from_file_location(f"registration_{commit}", rpath)
        rmod = importlib.util.module_from_spec(rspec)
        rspec.loader.exec_module(rmod)
        sys.modules[f"registration_{commit}"] = rmod
        src = src.replace("from mapcore.registration import", f"from registration_{commit} import")
    path = Path("/tmp") / f"featuremerge_base_{commit}.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location(f"featuremerge_base_{commit}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[f"featuremerge_base_{commit}"] = mod
    spec.loader.exec_module(mod)
    return mod


def timed(f):
    c0, w0 = time.process_time(), time.perf_counter()
    out = f()
    return out, time.process_time() - c0, time.perf_counter() - w0


def check(T, poses, label):
    """(placed, wrong, worst error) of transforms T against the truth; prints the wrong ones."""
    wrong, worst = [], (0.0, 0.0)
    for rid, t in T.items():
        e = transform_error(t, compose(invert(poses[1]), poses[rid]))
        worst = (max(worst[0], e[0]), max(worst[1], e[1]))
        if e[0] > TOL_M or e[1] > TOL_DEG:
            wrong.append((rid, e))
    for rid, e in wrong:
        # a wrong place (another office) or only beyond the tolerance (chained error); both fail
        kind = "WRONG MERGE" if e[0] > 0.5 or e[1] > 5.0 else "over tolerance"
        print(f"  {kind} {label}: robot {rid} off by {e[0]:.3f} m {e[1]:.2f} deg")
    return len(T), len(wrong), worst


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--maps", type=int, default=30)
    ap.add_argument("--scenario", default="office")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--baseline-pairs", type=int, default=4)
    ap.add_argument("--repeat", type=int, default=3, help="fresh merges timed (the median is printed)")
    ap.add_argument("--prev", action=argparse.BooleanOptionalAction, default=True,
                    help=f"also time the code at {PREV_COMMIT} on the 30 maps and their re-merge")
    ap.add_argument("--check-fresh", action="store_true",
                    help="also merge the grown maps afresh (no cache) and print the largest difference")
    args = ap.parse_args()
    if args.repeat < 1:
        ap.error(f"--repeat must be at least 1, not {args.repeat}")
    wgrid, wmeta = load_map(ROOT / "scenarios" / f"{args.scenario}_map.yaml")
    base = baseline_module()
    prev = baseline_module(PREV_COMMIT) if args.prev else None
    bad = 0

    # ---- 1. n maps from scratch
    maps, poses = team_maps(wgrid, wmeta, args.maps, args.seed)
    # The first merge in a process also pays one-time set-up (FFT plans per size, OpenCV's tables, the
    # allocator's first pages); a central merges many times a run, so the figure is a later merge's.
    T_first, cpu_first, _ = timed(lambda: featuremerge.estimate_transforms(maps, cache=False))
    fresh = []
    for _ in range(args.repeat):
        cache = featuremerge.MergeCache()
        T, cpu, wall = timed(lambda: featuremerge.estimate_transforms(maps, cache=cache))
        fresh.append((cpu, wall))
    cpu, wall = sorted(fresh)[len(fresh) // 2]
    placed, wrong, worst = check(T, poses, "fresh")
    bad += wrong
    _, cpu_known, _ = timed(lambda: merge_known([(g, m, compose(invert(poses[1]), poses[r]))
                                                 for r, (g, m) in maps.items()]))
    ids = sorted(maps)
    all_pairs = list(itertools.combinations(ids, 2))
    rng = np.random.default_rng(args.seed + 100)
    sample = [all_pairs[k] for k in rng.choice(len(all_pairs), args.baseline_pairs, replace=False)]

    def base_pairs():
        for i, j in sample:
            base.estimate_pair(*maps[i], *maps[j])
    _, cpu_bp, _ = timed(base_pairs)
    cpu_base = cpu_bp / len(sample) * len(all_pairs)
    print(f"{args.scenario}, {args.maps} robot maps (6-10 m windows), seed {args.seed}; CPU s (wall s)")
    print(f"fresh merge of {args.maps}: {cpu:.2f} s ({wall:.2f}), the median of {args.repeat} (least "
          f"{min(fresh)[0]:.2f} s; the first in this process {cpu_first:.2f} s, same result: {T_first == T}); "
          f"{cache.matched} of {len(all_pairs)} pairs matched; placed {placed}/{args.maps}, wrong {wrong}, "
          f"worst {worst[0]:.3f} m {worst[1]:.2f} deg")
    print(f"  baseline (every pair, {BASE_COMMIT}): {cpu_bp / len(sample):.3f} s a pair over "
          f"{len(sample)} sampled pairs -> {cpu_base:.0f} s for {len(all_pairs)}; ratio baseline / new "
          f"{cpu_base / cpu:.0f}x; known-pose merge of the same maps {cpu_known:.3f} s ({cpu / cpu_known:.0f}x)")
    if prev is not None:
        pcache = prev.MergeCache()
        Tp, cpu_p, _ = timed(lambda: prev.estimate_transforms(maps, cache=pcache))
        print(f"  previous version ({PREV_COMMIT}) on the same maps: {cpu_p:.2f} s, {pcache.matched} pairs "
              f"matched, placed {len(Tp)}; ratio previous / new {cpu_p / cpu:.2f}x")
    unplaced = sorted(set(ids) - set(T))
    if unplaced:
        print(f"  unplaced (kept aside, never guessed): {unplaced}")

    # ---- 2. re-merge: 4 maps grew, then nothing changed
    grown = set(ids[-4:]) if args.maps >= 5 else set(ids)
    maps2, _ = team_maps(wgrid, wmeta, args.maps, args.seed, grow=1.0, only=grown)
    m0 = cache.matched
    T2, cpu2, wall2 = timed(lambda: featuremerge.estimate_transforms(maps2, previous=T, cache=cache))
    p2, w2, worst2 = check(T2, poses, "re-merge")
    bad += w2
    print(f"re-merge, robots {sorted(grown)} grew by 1 m, previous transforms: {cpu2:.3f} s ({wall2:.3f}), "
          f"{cache.matched - m0} pairs matched; placed {p2}, wrong {w2}, worst {worst2[0]:.3f} m {worst2[1]:.2f} deg")
    if prev is not None:
        _, cpu2p, _ = timed(lambda: prev.estimate_transforms(maps2, previous=Tp, cache=pcache))
        print(f"  previous version ({PREV_COMMIT}), same re-merge: {cpu2p:.3f} s; ratio previous / new "
              f"{cpu2p / cpu2:.1f}x")
    T3, cpu3, wall3 = timed(lambda: featuremerge.estimate_transforms(maps2, previous=T2, cache=cache))
    print(f"re-merge, nothing changed: {cpu3 * 1000:.1f} ms ({wall3 * 1000:.1f} ms wall), same result: {T3 == T2}")
    if args.check_fresh:
        T2f = featuremerge.estimate_transforms(maps2, cache=False)
        both = set(T2) & set(T2f)
        dm = max((transform_error(T2[r], T2f[r])[0] for r in both), default=0.0)
        da = max((transform_error(T2[r], T2f[r])[1] for r in both), default=0.0)
        print(f"  incremental vs fresh on the grown maps: placed {len(T2)} / {len(T2f)}, largest "
              f"difference {dm:.3f} m {da:.2f} deg")

    # ---- 3. bench_merge's 4 office maps
    P4 = {1: (2.0, 3.0, 0.4), 2: (18.0, 2.5, -2.2), 3: (3.0, 11.0, 1.3), 4: (19.0, 12.0, 2.9)}
    owg, owm = load_map(ROOT / "scenarios" / "office_map.yaml")
    origins = {r: (0.013 * r, -0.013 * r) for r in P4}
    q4 = quadrant_maps(owg, owm, P4, origins=origins)
    # the same quadrants, each 0.5 m wider on every side: all four changed
    box = {1: (0, 0, 0.68, 0.68), 2: (0.32, 0, 1, 0.68), 3: (0, 0.32, 0.68, 1), 4: (0.32, 0.32, 1, 1)}
    q4g = {r: robot_map(owg, owm, frac_box(owg, owm, *box[r]), P4[r], origin=origins[r]) for r in P4}
    c4 = featuremerge.MergeCache()
    T4, cpu4, wall4 = timed(lambda: featuremerge.estimate_transforms(q4, cache=c4))
    Tb4, cpub4, _ = timed(lambda: base.estimate_transforms(q4))
    T4g, cpu4g, wall4g = timed(lambda: featuremerge.estimate_transforms(q4g, previous=T4, cache=c4))
    _, cpub4g, _ = timed(lambda: base.estimate_transforms(q4g, previous=Tb4))
    _, cpu4k, _ = timed(lambda: merge_known([(g, m, compose(invert(P4[1]), P4[r])) for r, (g, m) in q4.items()]))
    for T_, lab in ((T4, "4 fresh"), (T4g, "4 re-merge")):
        p_, w_, _ = check(T_, P4, lab)
        bad += w_ + (4 - p_)
    print(f"office 4 maps (bench_merge.py's): fresh {cpu4:.3f} s ({wall4:.3f}) vs baseline {cpub4:.3f} s "
          f"({cpub4 / cpu4:.1f}x); known-pose merge {cpu4k * 1000:.1f} ms")
    print(f"office 4 maps, all grown, previous transforms: {cpu4g:.3f} s ({wall4g:.3f}) vs baseline "
          f"{cpub4g:.3f} s ({cpub4g / cpu4g:.1f}x)")
    if prev is not None:
        pc4 = prev.MergeCache()
        Tp4, cpup4, _ = timed(lambda: prev.estimate_transforms(q4, cache=pc4))
        _, cpup4g, _ = timed(lambda: prev.estimate_transforms(q4g, previous=Tp4, cache=pc4))
        print(f"  previous version ({PREV_COMMIT}): fresh {cpup4:.3f} s ({cpup4 / cpu4:.2f}x), all grown "
              f"{cpup4g:.3f} s ({cpup4g / cpu4g:.2f}x)")
    print(f"RESULT {'ok' if bad == 0 else 'WRONG MERGES'}")
    return 0 if bad == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
