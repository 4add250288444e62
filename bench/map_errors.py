"""Where a finished run's map errors come from: each robot's own map against the truth, and every false
wall cell of the merged map by the robots that voted on it.

    python bench/map_errors.py RUN_DIR [--map TRUE_MAP.yaml]

Reads central's saved state (``RUN_DIR/state/central.pkl``: the last map of every robot and its
transform into the common frame) and the true map named in ``RUN_DIR/result.json`` (or ``--map``),
merges the maps again with central's own ``merge_known`` (the run's figures, to the digit, for a run
merged with known start poses), and prints:

- the merged map's occupied and free precision (world/evaluate.py ``map_quality``, as in result.json);
- each robot's map alone, in the common frame: the same two figures and its occupied cells;
- the merged map's false wall cells (occupied, not within one cell of a true wall) grouped by which
  robots' maps call the cell occupied and which call it free. A group "occupied by 3, free by 2" is a
  wall robot 3 drew where robot 2 saw free floor: the merge's vote is a tie and a tie is a wall
  (central/merge.py), so one robot's displaced wall is enough to put a false cell in the merged map.

The truth is read only here, after the run; no process of the run reads it.
"""
from __future__ import annotations

import argparse
import json
import pickle
import sys
from collections import Counter
from pathlib import Path

import numpy as np
from scipy import ndimage

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from central.merge import merge_known  # noqa: E402
from mapcore.grid import FREE, OCCUPIED, UNKNOWN, cell_to_world, world_to_cell  # noqa: E402
from mapcore.mapio import load_map  # noqa: E402
from world.evaluate import map_quality  # noqa: E402


def values_at(grid, meta, transform, x, y) -> np.ndarray:
    """The robot map's class at common-frame points (x, y); UNKNOWN outside it (as merge_known reads)."""
    tx, ty, th = transform
    dx, dy = x - tx, y - ty
    c, s = np.cos(th), np.sin(th)
    rows, cols = world_to_cell(meta, c * dx + s * dy, -s * dx + c * dy)
    ok = (rows >= 0) & (rows < grid.shape[0]) & (cols >= 0) & (cols < grid.shape[1])
    out = np.full(x.shape, UNKNOWN, np.int8)
    out[ok] = grid[rows[ok], cols[ok]]
    return out


def false_walls(merged, meta, true_grid, true_meta) -> tuple[np.ndarray, np.ndarray]:
    """Common-frame centres (x, y) of the merged map's occupied cells not within one cell of a true wall
    (map_quality's test: outside the true map counts as wall)."""
    rows, cols = np.nonzero(merged == OCCUPIED)
    x, y = cell_to_world(meta, rows, cols)
    tr, tc = world_to_cell(true_meta, x, y)
    h, w = true_grid.shape
    inside = (tr >= 0) & (tr < h) & (tc >= 0) & (tc < w)
    near = ndimage.binary_dilation(true_grid != FREE, structure=np.ones((3, 3), bool))
    bad = inside & ~near[np.clip(tr, 0, h - 1), np.clip(tc, 0, w - 1)]
    return x[bad], y[bad]


def vote_groups(maps: dict, x, y) -> Counter:
    """Counter of ((robots calling it occupied), (robots calling it free)) over the points (x, y)."""
    votes = {k: values_at(g, m, t, x, y) for k, (g, m, t) in maps.items()}
    groups = Counter()
    for i in range(x.size):
        occ = tuple(k for k in sorted(votes) if votes[k][i] == OCCUPIED)
        free = tuple(k for k in sorted(votes) if votes[k][i] == FREE)
        groups[(occ, free)] += 1
    return groups


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--map", type=Path, help="the true map's YAML (default: the one result.json names)")
    args = ap.parse_args(argv)
    state = args.run_dir / "state" / "central.pkl"
    if not state.is_file():
        ap.error(f"{state}: no central state (a run writes it under OUT/state)")
    true_path = args.map or Path(json.loads((args.run_dir / "result.json").read_text())["settings"]["map"])
    true_grid, true_meta = load_map(true_path)
    with open(state, "rb") as f:
        central = pickle.load(f)
    if not central.transforms:
        print("central placed no map: nothing to attribute")
        return 1
    maps = {k: (np.asarray(central.maps[k][0]), central.maps[k][1], central.transforms[k])
            for k in sorted(central.maps) if k in central.transforms}
    merged, meta = merge_known(list(maps.values()))
    q = map_quality(merged, meta, true_grid, true_meta)
    print(f"merged map: occupied precision {q['occupied_precision']}, free precision {q['free_precision']}, "
          f"{int((merged == OCCUPIED).sum())} occupied cells")
    for k, (g, m, t) in maps.items():
        own = map_quality(*merge_known([(g, m, t)]), true_grid, true_meta)
        print(f"robot {k} alone: occupied precision {own['occupied_precision']}, free precision "
              f"{own['free_precision']}, {int((g == OCCUPIED).sum())} occupied cells")
    x, y = false_walls(merged, meta, true_grid, true_meta)
    print(f"false wall cells in the merged map: {x.size}, by the robots' votes:")
    for (occ, free), n in vote_groups(maps, x, y).most_common():
        said_free = ", ".join(map(str, free)) or "none"
        print(f"  {n:6d} ({100.0 * n / max(1, x.size):4.1f} %)  occupied by {', '.join(map(str, occ))}; "
              f"free by {said_free}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
