"""Policies side by side against the reach bound: one table per map, a row per team size and range.

Each ``--tree`` / ``--thesis`` is the summary.csv of a ``relaymap sweep`` (several may be given, e.g. seed 1
of every cell and seeds 2 and 3 of some); rows of the same cell are pooled and their mean is shown, with
the number of runs. The bound is the sweep's own ``bound_pct`` (world/reach_bound.py). For example:

    relaymap sweep --scenario house --robots 1 2 3 4 --range 2 3 4 5 --seeds 1 --jobs 2 --out runs/tree-house
    relaymap sweep --scenario house --robots 1 2 3 4 --range 2 3 --seeds 2 3 --jobs 2 --out runs/tree-house-23
    relaymap sweep --scenario house --policy thesis ... --out runs/thesis-house
    python bench/policy_table.py --tree runs/tree-house/summary.csv runs/tree-house-23/summary.csv \\
        --thesis runs/thesis-house/summary.csv

A cell passes when the tree's mean completion is at least 90 % of the bound and at least the thesis's.
"""
from __future__ import annotations

import argparse
import csv
from collections import defaultdict


def read(paths) -> dict:
    """(robots, range) -> summary.csv rows, pooled over ``paths``."""
    out = defaultdict(list)
    for path in paths or []:
        with open(path, newline="") as f:
            for r in csv.DictReader(f):
                out[(int(r["robots"]), float(r["range_m"]))].append(r)
    return out


def mean(rows, col):
    vals = [float(r[col]) for r in rows if r.get(col) not in (None, "", "None")]
    return sum(vals) / len(vals) if vals else None


def fmt(v, digits=1):
    return "-" if v is None else f"{v:.{digits}f}"


def table(tree: dict, thesis: dict) -> tuple[list[str], int]:
    """The markdown lines, and the number of cells that fail."""
    lines = ["| robots | range | bound % | thesis % (runs) | tree % (runs) | tree / bound | iterations | sim s | "
             "failed runs | pass |", "|---|---|---|---|---|---|---|---|---|---|"]
    failed = 0
    for n, r in sorted(set(tree) | set(thesis)):
        t, th = tree.get((n, r), []), thesis.get((n, r), [])
        bound = mean(t or th, "bound_pct")
        c_tree, c_th = mean(t, "completion_pct"), mean(th, "completion_pct")
        of_bound = 100.0 * c_tree / bound if c_tree is not None and bound else None
        ok = (c_tree is not None and of_bound is not None and of_bound >= 90.0
              and (c_th is None or c_tree >= c_th))
        failed += not ok
        bad = sum(1 for x in t if x.get("status") != "ok")
        lines.append(f"| {n} | {r:g} m | {fmt(bound)} | {fmt(c_th)} ({len(th)}) | {fmt(c_tree)} ({len(t)}) | "
                     f"{fmt(of_bound)} % | {fmt(mean(t, 'iterations'))} | {fmt(mean(t, 'sim_time_s'), 0)} | {bad} | "
                     f"{'yes' if ok else 'no'} |")
    return lines, failed


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--tree", nargs="+", required=True, help="summary.csv of relay-tree sweeps")
    p.add_argument("--thesis", nargs="*", default=[], help="summary.csv of thesis-policy sweeps")
    args = p.parse_args()
    lines, failed = table(read(args.tree), read(args.thesis))
    print("\n".join(lines))
    print(f"\n{failed} cell(s) fail")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
