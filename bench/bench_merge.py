"""Benchmark: one feature-mode merge of 4 robot maps of the built-in office.

Run: ``python bench/bench_merge.py [runs]``. Cuts scenarios/office_map.yaml into 4 overlapping quadrants,
each held in its own robot frame (rotated and shifted start pose, origin off the lattice), then times
``central.featuremerge.estimate_transforms`` followed by ``central.merge.merge_known`` (median of
``runs``, default 7) against ``merge_known`` alone with the true transforms, measured in the same run.
Prints both times, their ratio and each robot's transform error. Exits non-zero if a robot is missing
or placed worse than 0.10 m / 2 degrees.
"""
from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from bench.common import invert, quadrant_maps, transform_error  # noqa: E402
from central.featuremerge import estimate_transforms  # noqa: E402
from central.merge import merge_known  # noqa: E402
from mapcore.mapio import load_map  # noqa: E402
from mapcore.poses import compose  # noqa: E402

# Start poses in the office's world frame; robot 1 is the anchor, so truth is inv(P1) * Pk.
POSES = {1: (2.0, 3.0, 0.4), 2: (18.0, 2.5, -2.2), 3: (3.0, 11.0, 1.3), 4: (19.0, 12.0, 2.9)}


def main() -> int:
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 7
    wgrid, wmeta = load_map(ROOT / "scenarios" / "office_map.yaml")
    # Each quadrant in its robot's frame, its lower-left corner off the lattice by (0.013, -0.013) * id.
    maps = quadrant_maps(wgrid, wmeta, POSES, origins={rid: (0.013 * rid, -0.013 * rid) for rid in POSES})
    truth = {rid: compose(invert(POSES[1]), POSES[rid]) for rid in POSES}

    def features_merge():
        T = estimate_transforms(maps)
        return T, merge_known([(g, m, T[i]) for i, (g, m) in maps.items() if i in T])

    def known_merge():
        return merge_known([(g, m, truth[i]) for i, (g, m) in maps.items()])

    features_merge()                                          # warm-up (imports, OpenCV init)
    t_feat, t_known = [], []
    for _ in range(runs):
        t0 = time.perf_counter()
        T, _ = features_merge()
        t_feat.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        known_merge()
        t_known.append(time.perf_counter() - t0)
    mf, mk = statistics.median(t_feat), statistics.median(t_known)
    # What central pays once every robot is placed: the previous transforms verify, no correlative search.
    t_again = []
    for _ in range(runs):
        t0 = time.perf_counter()
        T2 = estimate_transforms(maps, previous=T)
        merge_known([(g, m, T2[i]) for i, (g, m) in maps.items() if i in T2])
        t_again.append(time.perf_counter() - t0)
    ma = statistics.median(t_again)

    sizes = ", ".join(f"{i}: {g.shape[1]}x{g.shape[0]}" for i, (g, m) in maps.items())
    print(f"office, 4 robot maps ({sizes} cells at {wmeta.resolution} m), median of {runs} runs")
    print(f"features merge (estimate_transforms + merge_known): {mf * 1000:8.1f} ms")
    print(f"known merge    (merge_known, true transforms):      {mk * 1000:8.1f} ms")
    print(f"ratio features / known: {mf / mk:.1f}x")
    print(f"features re-merge with the previous transforms: {ma * 1000:8.1f} ms ({ma / mk:.1f}x known)")
    ok = True
    for rid in sorted(truth):
        if rid not in T:
            print(f"robot {rid}: NOT PLACED")
            ok = False
            continue
        d, a = transform_error(T[rid], truth[rid])
        ok &= d <= 0.10 and a <= 2.0
        print(f"robot {rid}: error {d:.3f} m {a:.3f} deg")
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
