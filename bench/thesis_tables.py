"""relaymap next to the thesis's Tables 4.1 (house) and 4.2 (office): iterations and map completion for
1 to 4 robots at 2 to 5 m of radio range.

The thesis's figures (Cappel 2020, chapter 4; ROS, Gazebo, gmapping, perfect odometry, one run per cell)
are reference data in relaymap/thesis.py. relaymap's come from a ``relaymap sweep`` of the same grid, e.g.

    relaymap sweep --scenario house --robots 1 2 3 4 --range 2 3 4 5 --seeds 1 --jobs 2 --out runs/th-house
    python bench/thesis_tables.py --house runs/th-house/summary.csv [--office runs/th-office/summary.csv]

and the table prints both, with relaymap's mean over the sweep's seeds (and their number).
"""
from __future__ import annotations

import argparse
import csv
from collections import defaultdict

from relaymap.thesis import THESIS


def read_sweep(path: str) -> dict:
    """(robots, range) -> list of summary.csv rows of a ``relaymap sweep``."""
    out = defaultdict(list)
    with open(path, newline="") as f:
        for r in csv.DictReader(f):
            out[(int(r["robots"]), float(r["range_m"]))].append(r)
    return out


def _mean(rows, col):
    vals = [float(r[col]) for r in rows if r[col] not in ("", "None")]
    return sum(vals) / len(vals) if vals else None


def table(name: str, rows: dict) -> list[str]:
    """Markdown lines: the thesis's cell and relaymap's mean over seeds, for every cell of either."""
    lines = [f"| {name}: robots | range | thesis iterations | thesis completion | relaymap iterations | "
             "relaymap completion | occupied precision | runs |", "|---|---|---|---|---|---|---|---|"]
    keys = sorted(set(THESIS[name]) | {(n, int(r)) for n, r in rows if float(r).is_integer()})
    for n, rng in keys:
        it, comp = THESIS[name].get((n, rng), (None, None))
        ours = rows.get((n, float(rng)), [])

        def fmt(v, spec):
            return "" if v is None else format(v, spec)
        lines.append(f"| {n} | {rng} m | {fmt(it, 'd')} | {fmt(comp, '.2f')} | {fmt(_mean(ours, 'iterations'), '.1f')} | "
                     f"{fmt(_mean(ours, 'completion_pct'), '.2f')} | {fmt(_mean(ours, 'occupied_precision'), '.3f')} | "
                     f"{len(ours)} |")
    return lines


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--house", help="summary.csv of a house sweep")
    ap.add_argument("--office", help="summary.csv of an office sweep")
    args = ap.parse_args(argv)
    if not (args.house or args.office):
        ap.error("give --house and/or --office (a relaymap sweep's summary.csv)")
    for name in ("house", "office"):
        path = getattr(args, name)
        if path:
            print("\n".join(table(name, read_sweep(path))))
            print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
