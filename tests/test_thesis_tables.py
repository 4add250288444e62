"""bench/thesis_tables.py: a sweep's summary next to the thesis's tables."""
import csv
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import thesis_tables  # noqa: E402
from relaymap.sweep import COLUMNS  # noqa: E402


def test_a_sweep_is_set_beside_the_thesis_cell_by_cell(tmp_path):
    path = tmp_path / "summary.csv"
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        for seed, comp, it in ((1, 90.0, 8), (2, 94.0, 10)):
            w.writerow({c: "" for c in COLUMNS} | {"robots": 3, "range_m": 4.0, "seed": seed, "iterations": it,
                                                    "completion_pct": comp, "occupied_precision": 0.98})
    lines = thesis_tables.table("house", thesis_tables.read_sweep(str(path)))
    row = next(line for line in lines if line.startswith("| 3 | 4 m |"))
    assert row == "| 3 | 4 m | 7 | 96.17 | 9.0 | 92.00 | 0.980 | 2 |"
    assert len(lines) == 2 + 16  # every cell of the thesis's table, run or not
    assert "| 1 | 2 m | 5 | 15.38 |  |  |  | 0 |" in lines
