"""bench/bench_slam_team.py: a recorded multi-robot run replays to the run's own estimates."""
from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import bench_slam_team as team  # noqa: E402


def test_replay_reproduces_the_run_and_scores_it(tmp_path):
    # long enough for teammate fixes (robot 3 takes its first at 55 s)
    path = team.record(tmp_path / "house.npz", "house", 3, 4.0, 1, until_s=70.0)
    res = team.replay(path, {})
    assert set(res["robots"]) == {1, 2, 3}
    import numpy as np
    d = np.load(path)
    assert sum(len(d[f"r{i}_fixes"]) for i in (1, 2, 3)) > 0  # teammate fixes happened, and replay too
    for r in res["robots"].values():
        assert r["scans"] > 80
        assert r["max_diff_from_run"] == 0.0  # same inputs, same estimates: no wall-clock dependence
        assert r["rmse_m"] < 0.05 and r["rmse_m"] <= r["odom_rmse_m"] + 0.005
        assert 0.0 < r["occupied_precision"] <= 1.0
    assert res["merged"]["free_precision"] > 0.95
    # A variant really changes the tracker: with matching off in effect (a zero search window and no
    # refinement) the estimate is no longer the run's.
    other = team.replay(path, {"search_xy": 0.02, "match.refine_iters": 0, "match.gn_iters": 0})
    assert any(r["max_diff_from_run"] > 0.0 for r in other["robots"].values())


def test_variant_keys_name_slam_config_and_match_fields():
    import pytest

    from agents.slam import SlamConfig

    kw = team._parse_variant("insert_dist=0.2,match.jump_min_support=30.0,mate_fix=False")
    assert kw == {"insert_dist": 0.2, "match.jump_min_support": 30.0, "mate_fix": False}
    cfg = team.variant_config(SlamConfig(range_max=4.0), kw)
    assert (cfg.range_max, cfg.insert_dist, cfg.mate_fix, cfg.match.jump_min_support) == (4.0, 0.2, False, 30.0)
    assert team.variant_config(SlamConfig(), {}) == SlamConfig()  # the default replay is the robots' tracker
    for bad in ("match.nope=1", "nope=1", "match=1"):
        with pytest.raises(SystemExit, match="nope|match"):
            team._parse_variant(bad)


def test_seed_bench_runs_each_variant_in_closed_loop_and_restores_the_tracker():
    import agents.robot
    import bench_slam_seeds as seeds

    original = agents.robot.PoseTracker
    base = seeds.run_one("house", 2, 4.0, 1, {}, until_s=20.0)
    blind = seeds.run_one("house", 2, 4.0, 1, {"search_xy": 0.02, "match.refine_iters": 0, "match.gn_iters": 0},
                          until_s=20.0)
    assert agents.robot.PoseTracker is original
    assert base["worst_ate_rmse_m"] < 0.05 and 0.0 < base["occupied_precision"] <= 1.0
    assert blind["worst_ate_rmse_m"] != base["worst_ate_rmse_m"]  # the variant drove the robots
    again = seeds.run_one("house", 2, 4.0, 1, {}, until_s=20.0)
    assert again == {**base, "wall_s": again["wall_s"]}  # same seed, same run: nothing depends on wall time


def test_paired_summary_compares_each_variant_with_the_default_on_the_same_recordings():
    def res(occ, rmse):
        return {"merged": {"occupied_precision": occ}, "robots": {1: {"rmse_m": rmse}, 2: {"rmse_m": rmse / 2}}}

    paths = ["a", "b", "c"]
    results = {"default": {"a": res(0.90, 0.05), "b": res(0.95, 0.04), "c": res(0.80, 0.10)},
               "v": {"a": res(0.93, 0.03), "b": res(0.94, 0.04), "c": res(0.80, 0.06)}}
    lines = team.paired_summary(results, paths)
    assert lines[0].startswith("default: merged occupied precision +0.0000")
    # (+0.03 - 0.01 + 0) / 3 on average, worst -0.01, one better, one worse, one tied; worst ATE 0.06 m
    assert lines[1] == ("v: merged occupied precision +0.0067 on average against the default (min -0.0100;"
                        " better on 1, worse on 1 of 3 recordings); worst robot ATE RMSE 0.060 m")


def test_seed_summary_pairs_the_runs_seed_by_seed():
    import bench_slam_seeds as seeds

    base = [{"occupied_precision": q} for q in (0.90, 0.95, 0.80, None)]
    runs = [{"occupied_precision": q} for q in (0.93, 0.94, 0.80, 0.50)]
    line = seeds.seed_summary(base, runs)
    # differences +0.03, -0.01, 0, +0.5 (a run with no map counts as 0): mean +0.13, sd 0.247
    assert line.startswith("+0.1300 +- 0.1236 ")
    assert "better on 2, worse on 1 of 4 seeds" in line
