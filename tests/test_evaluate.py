import json
import math

import cv2
import numpy as np
import pytest

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta, world_to_cell
from world import evaluate
from world.evaluate import (complete_mask_cached, completion_pct, path_length, reachable_free, render_final,
                            visible_cells, write_result)

RES = 0.05


def box(w_m, h_m, wall=2):
    """A free room of w_m x h_m inside `wall`-cell walls, unknown beyond; origin at (0, 0)."""
    w, h = int(round(w_m / RES)), int(round(h_m / RES))
    g = np.full((h + 2 * wall + 4, w + 2 * wall + 4), UNKNOWN, dtype=np.int8)
    g[2:-2, 2:-2] = OCCUPIED
    g[2 + wall:-2 - wall, 2 + wall:-2 - wall] = FREE
    return g, GridMeta(RES, 0.0, 0.0)


def two_rooms(gap_m):
    """Two 2 x 2 m rooms side by side; the wall between has a gap of gap_m (0 = sealed)."""
    g, meta = box(4.1, 2.0)
    c = g.shape[1] // 2
    g[:, c - 1:c + 1] = np.where(g[:, c - 1:c + 1] == FREE, OCCUPIED, g[:, c - 1:c + 1])
    if gap_m > 0:
        mid = g.shape[0] // 2
        k = int(round(gap_m / RES))
        g[mid - k // 2:mid - k // 2 + k, c - 1:c + 1] = FREE
    return g, meta, c


def test_reachable_excludes_gap_narrower_than_robot():
    for gap, expect in ((0.3, False), (0.8, True)):
        g, meta, c = two_rooms(gap)
        reach = reachable_free(g, meta, (0.8, 1.2), robot_radius=0.2)
        assert reach[:, :c - 1].any()
        assert reach[:, c + 1:].any() == expect, gap


def test_reachable_keeps_robot_radius_from_walls():
    g, meta = box(2.0, 2.0)
    reach = reachable_free(g, meta, (1.2, 1.2), robot_radius=0.2)
    rows, cols = np.nonzero(reach)
    xs = (cols + 0.5) * RES
    # The free area spans x in [0.2, 2.2]; centres within 0.2 m of a wall face are excluded.
    assert xs.min() > 0.4 and xs.max() < 2.0
    assert reach.sum() > 0.8 * ((2.0 - 0.4) / RES) ** 2
    assert not reachable_free(g, meta, (50.0, 50.0), 0.2).any()


def test_visible_cells_exclude_sealed_room_but_see_its_wall():
    g, meta, c = two_rooms(0.0)
    reach = reachable_free(g, meta, (0.8, 1.2), robot_radius=0.2)
    seen = visible_cells(g, meta, reach, range_max=3.5)
    assert not seen[:, c + 1:].any()           # nothing inside the sealed room
    assert seen[:, c - 1].any()                # the near face of the dividing wall
    left_free = g[:, :c - 1] == FREE
    assert seen[:, :c - 1][left_free].all()    # every free cell of the open room
    assert not seen[g == UNKNOWN].any()        # unknown beyond the outer wall is never reached


def test_visible_cells_respect_range():
    g, meta = box(8.0, 1.0)
    reach = np.zeros_like(g, dtype=bool)
    r, c = world_to_cell(meta, 1.0, 0.6)
    reach[r, c] = True
    seen = visible_cells(g, meta, reach, range_max=2.0)
    cols = np.nonzero(seen.any(axis=0))[0]
    x_far = (cols.max() + 1) * RES
    assert 2.6 < x_far <= 3.1  # sampled from x = 1.0 (cell centre 1.025), range 2.0 m


def test_completion_full_half_and_empty():
    g, meta = box(3.0, 2.0)
    reach = reachable_free(g, meta, (1.5, 1.2), 0.2)
    complete = visible_cells(g, meta, reach)
    assert completion_pct(g, meta, complete, meta) == pytest.approx(100.0)
    merged = g.copy()
    merged[:, : g.shape[1] // 2] = UNKNOWN
    assert completion_pct(merged, meta, complete, meta) == pytest.approx(50.0, abs=3.0)
    assert completion_pct(np.full_like(g, UNKNOWN), meta, complete, meta) == 0.0
    assert completion_pct(g, meta, np.zeros_like(complete), meta) == 0.0


def test_completion_looks_up_merged_cells_by_world_position():
    g, meta = box(3.0, 2.0)
    complete = visible_cells(g, meta, reachable_free(g, meta, (1.5, 1.2), 0.2))
    # A coarser merged map in another frame origin that covers only x < 1.8 (known = free here).
    mmeta = GridMeta(0.1, -1.0, -1.0)
    merged = np.full((60, 28), FREE, dtype=np.int8)  # x from -1.0 to 1.8
    pct = completion_pct(merged, mmeta, complete, meta)
    cols = np.nonzero(complete.any(axis=0))[0]
    xs = (cols + 0.5) * RES
    expect = 100.0 * complete[:, cols[xs < 1.8]].sum() / complete.sum()
    assert pct == pytest.approx(expect)
    assert 40.0 < pct < 70.0


def test_complete_mask_cached(tmp_path, monkeypatch):
    g, meta = box(2.0, 2.0)
    a = complete_mask_cached("t/x", g, meta, (1.2, 1.2), 0.2, cache_dir=tmp_path)
    files = list(tmp_path.glob("complete_t_x_*.npy"))
    assert len(files) == 1
    monkeypatch.setattr(evaluate, "visible_cells", lambda *a, **k: pytest.fail("cache not used"))
    b = complete_mask_cached("t/x", g, meta, (1.2, 1.2), 0.2, cache_dir=tmp_path)
    assert np.array_equal(a, b) and a.any()
    monkeypatch.undo()
    complete_mask_cached("t/x", g, meta, (1.2, 1.2), 0.2, range_max=2.0, cache_dir=tmp_path)
    assert len(list(tmp_path.glob("complete_t_x_*.npy"))) == 2  # a parameter change is a new entry


def test_path_length():
    assert path_length([]) == 0.0
    assert path_length([(0, 0, 0)]) == 0.0
    assert path_length([(0, 0), (3, 4), (3, 0, 1.0)]) == pytest.approx(9.0)


def test_render_final(tmp_path):
    g, meta = box(6.0, 3.0)
    merged = np.full_like(g, UNKNOWN)
    merged[-6:] = g[-6:]  # only the north wall (largest y) is known
    out = render_final(tmp_path / "sub" / "final.png", merged, meta, g, meta,
                       paths={1: [(1.0, 1.0), (2.0, 1.5), (3.0, 2.5)], 2: [(1.0, 1.0), (1.0, 2.0)]},
                       source_xy=(0.8, 0.8), final_poses={1: (3.0, 2.5, 0.0), 2: (1.0, 2.0, math.pi / 2)},
                       links=[((0.8, 0.8), (1.0, 2.0))])
    img = cv2.imread(str(out))
    assert img.shape[1] >= 800
    h, w = img.shape[:2]
    scale = w / g.shape[1]
    wall_px = int(3 * scale)  # wall rows are cells 2 and 3 from either edge
    # North up: the known (black) wall is at the top; the south wall is only faintly drawn from the truth.
    assert (img[wall_px, int(0.6 * w)] < 60).all()
    assert (abs(img[h - 1 - wall_px, int(0.6 * w)].astype(int) - 170) < 5).all()
    # Robot 1's colour appears near its final pose (x = 3.0 m, y = 2.5 m).
    scale = w / g.shape[1]
    cx, cy = int(3.0 / RES * scale), int(h - 2.5 / RES * scale)
    patch = img[cy - 3:cy + 4, cx - 3:cx + 4].reshape(-1, 3)
    assert any(tuple(p) == evaluate.PALETTE[1] for p in patch)


def test_write_result_order_and_nan(tmp_path):
    res = {"scenario": "house", "robots": np.int64(3), "completion_pct": np.float64(96.5),
           "iterations": 7, "ate": float("nan"), "paths": {"1": 2.5}}
    p = write_result(tmp_path / "r" / "result.json", res)
    text = p.read_text()
    assert list(json.loads(text)) == list(res)
    assert json.loads(text)["ate"] is None and json.loads(text)["robots"] == 3
    assert text.startswith('{\n  "scenario"')


def test_write_trajectories_holds_the_rows_ate_summarises(tmp_path):
    import csv
    import gzip

    from world.evaluate import TRAJECTORY_COLUMNS, ate, write_trajectories
    from world.trajectory_log import TrajectoryLog

    logs = {1: TrajectoryLog(capacity=1), 2: TrajectoryLog()}
    logs[1].add(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    logs[1].add(2, (0.1, 0.0, 0.01), (0.2, 0.0, 0.05))  # past the capacity: the arrays grow
    logs[1].add(4, (0.2, 0.0, 0.02), (0.4, 0.0, 0.1))  # never estimated: left out
    logs[2].add(0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    assert logs[1].set_estimate(2, (0.12, -0.01, 0.02)) and logs[1].set_estimate(0, (0.0, 0.0, 0.0))
    assert logs[2].set_estimate(0, (0.01, 0.0, 0.0))
    assert not logs[2].set_estimate(1, (9.0, 9.0, 9.0))  # a tick the world never logged
    path = write_trajectories(tmp_path / "trajectories.csv.gz", 0.1, {i: g.matched() for i, g in logs.items()})
    with gzip.open(path, "rt") as f:
        rows = list(csv.DictReader(f))
    assert tuple(rows[0]) == TRAJECTORY_COLUMNS
    assert [(r["robot"], r["t"]) for r in rows] == [("1", "0.00"), ("1", "0.20"), ("2", "0.00")]
    got = [(float(r["est_x"]), float(r["est_y"]), float(r["est_th"])) for r in rows if r["robot"] == "1"]
    ref = [(float(r["true_x"]), float(r["true_y"]), float(r["true_th"])) for r in rows if r["robot"] == "1"]
    _, truth, est, _ = logs[1].matched()
    assert ate(got, ref) == ate(est, truth)
    assert float(rows[1]["odom_x"]) == 0.2
    assert not list(tmp_path.glob("*.tmp"))


def test_a_trajectory_log_refuses_a_tick_out_of_order():
    from world.trajectory_log import TrajectoryLog

    log = TrajectoryLog()
    log.add(5, (0, 0, 0), (0, 0, 0))
    log.add(5, (1, 2, 3), (4, 5, 6))  # the same tick's inputs again: its row, replaced
    assert log.set_estimate(5, (7, 8, 9))
    ticks, truth, est, odom = log.matched()
    assert ticks.tolist() == [5] and truth.tolist() == [[1, 2, 3]] and odom.tolist() == [[4, 5, 6]]
    with pytest.raises(ValueError, match="before the last"):
        log.add(4, (0, 0, 0), (0, 0, 0))
    assert log.has(5) and not log.has(4)
