"""Ground-truth metrics added for SLAM: trajectory error and map precision."""
import numpy as np
import pytest

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta
from world.evaluate import ate, map_quality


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
