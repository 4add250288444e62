"""Ground-truth metrics added for SLAM: trajectory error and map precision."""
import numpy as np
import pytest

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta
from world.evaluate import ate, completion_pct, map_quality


def test_ate_is_zero_for_identical_and_measures_offsets():
    truth = [(0.1 * i, 0.0, 0.0) for i in range(10)]
    assert ate(truth, truth)["rmse_m"] == 0.0
    shifted = [(x + 0.03, y - 0.04, th + np.radians(2)) for x, y, th in truth]
    r = ate(shifted, truth)
    assert r["rmse_m"] == pytest.approx(0.05, abs=1e-6) and r["max_m"] == pytest.approx(0.05, abs=1e-6)
    assert r["rmse_deg"] == pytest.approx(2.0, abs=1e-3)
    wrapped = [(x, y, np.pi - 0.01) for x, y, _ in truth]
    assert ate(wrapped, [(x, y, -np.pi + 0.01) for x, y, _ in truth])["max_deg"] == pytest.approx(np.degrees(0.02), abs=1e-3)


def test_map_quality_counts_false_walls_and_false_free():
    true = np.full((20, 20), FREE, np.int8)
    true[:, 0] = OCCUPIED
    meta = GridMeta(0.05, 0.0, 0.0)
    merged = true.copy()
    q = map_quality(merged, meta, true, meta)
    assert q == {"occupied_precision": 1.0, "free_precision": 1.0}
    merged[10, 1] = OCCUPIED  # next to the wall: tolerated
    merged[10, 15] = OCCUPIED  # in the open: wrong
    merged[5, 0] = FREE  # inside the wall: wrong
    q = map_quality(merged, meta, true, meta)
    assert q["occupied_precision"] == pytest.approx(20 / 21, abs=1e-3)
    assert q["free_precision"] < 1.0
    assert map_quality(np.full((3, 3), UNKNOWN, np.int8), meta, true, meta)["free_precision"] is None


@pytest.mark.parametrize("nudge", [0.0, 1e-9, -1e-9])
def test_map_quality_on_a_truth_half_a_cell_off_scores_each_side_by_half(nudge):
    # The true map's columns are half a cell off the merged map's (the house's are): every merged cell
    # centre sits on a true cell boundary, and each side counts for half, however the rounding falls.
    true = np.full((20, 20), FREE, np.int8)
    true[:, 10] = OCCUPIED                      # x in [0.525, 0.575]
    true_meta = GridMeta(0.05, 0.025 + nudge, 0.0)
    merged = np.full((20, 20), UNKNOWN, np.int8)
    merged[1:, 10:13] = OCCUPIED                # centres 0.525 and 0.575 touch the wall, 0.625 one cell off
    merged[:, 2:10] = FREE
    merged[:, 13:] = FREE
    merged[0, 10] = FREE                        # its centre on the wall's edge: half free
    q = map_quality(merged, GridMeta(0.05, 0.0, 0.0), true, true_meta)
    # 0.625 touches true column 11 (next to the wall) and 12 (two off): half right
    assert q["occupied_precision"] == round(19 * 2.5 / 57, 4)
    assert q["free_precision"] == round(300.5 / 301, 4)


def test_map_quality_off_a_boundary_takes_the_one_cell_it_is_in():
    # Moved a micrometre, every centre is inside one true cell again: the figure is one side's.
    true = np.full((20, 20), FREE, np.int8)
    true[:, 10] = OCCUPIED
    merged = np.full((20, 20), UNKNOWN, np.int8)
    merged[:, 10:13] = OCCUPIED
    ahead = map_quality(merged, GridMeta(0.05, 0.0, 0.0), true, GridMeta(0.05, 0.025 + 1e-6, 0.0))
    behind = map_quality(merged, GridMeta(0.05, 0.0, 0.0), true, GridMeta(0.05, 0.025 - 1e-6, 0.0))
    assert {ahead["occupied_precision"], behind["occupied_precision"]} == {1.0, round(2 / 3, 4)}


def test_completion_counts_a_centre_on_the_edge_of_the_known_map_by_half():
    merged = np.full((20, 20), UNKNOWN, np.int8)
    merged[:, :10] = FREE                       # known for x < 0.5
    true_meta = GridMeta(0.05, 0.025, 0.0)      # true centres at 0.05, 0.10, ...: on merged boundaries
    mask = np.ones((20, 20), bool)
    # true columns 0-8 touch two known cells, column 9 (x = 0.5) one known and one unknown
    assert completion_pct(merged, GridMeta(0.05, 0.0, 0.0), mask, true_meta) == pytest.approx(100 * 9.5 / 20)
