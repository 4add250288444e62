"""bench/bench_slam_layouts.py: a generated layout runs in closed loop, paired with a variant, and resumes."""
from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import bench_slam_layouts as bench  # noqa: E402

# matching off in effect: a zero search window and no refinement, so the variant's runs differ
BLIND = "search_xy=0.02,match.refine_iters=0,match.gn_iters=0"


def test_one_small_layout_with_a_variant_then_resumed(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("RELAYMAP_CACHE", str(tmp_path / "cache"))
    results = tmp_path / "layouts.json"
    args = ["--kinds", "house", "--layouts", "2", "--builtin", "--robots", "2", "--until", "20",
            "--results", str(results), "--variant", BLIND]
    assert bench.main(args) == 0
    out = capsys.readouterr().out
    doc = json.loads(results.read_text())
    assert doc["settings"] == {"robots": 2, "range_m": 4.0, "until_s": 20.0}
    base, blind = doc["runs"]["default|house:2|1"], doc["runs"][f"{BLIND}|house:2|1"]
    assert (tmp_path / "cache" / "layouts" / "gen_house_2.yaml").is_file()
    for r in (base, blind):
        assert r["name"] == "gen_house_2" and set(r["ate"]) == {"1", "2"}
        assert 150 <= r["scans"] <= 2 * 20 * 5 + 2       # both robots' 5 Hz scans over 20 sim s
        assert r["tracker_cpu_ms_per_scan"] > 0 and r["icp_cpu_ms_per_scan"] > 0
        assert r["cpu_over_icp"] == pytest.approx(r["tracker_cpu_ms_per_scan"] / r["icp_cpu_ms_per_scan"], rel=1e-6)
        assert 0.0 < r["occupied_precision"] <= 1.0 and r["free_precision"] > 0.95
    assert base["worst_ate_rmse_m"] < 0.05
    assert blind["worst_ate_rmse_m"] != base["worst_ate_rmse_m"]   # the variant drove the robots
    assert "gen_house_2 (seed 1):" in out and "r1 " in out and "r2 " in out and "x plain ICP" in out
    assert "against the default: occupied" in out and "paired occupied precision:" in out

    # Resumed: both runs are kept, nothing runs again, and the report is the same.
    def no_run(*a, **k):
        raise AssertionError("a kept run was run again")
    monkeypatch.setattr(bench, "run_layout", no_run)
    assert bench.main(args + ["--resume"]) == 0
    again = capsys.readouterr().out
    assert "0 runs to do, 2 kept" in again
    assert again.split("\n", 1)[1].rsplit("\n", 2)[0] == out.split("\n", 3)[3].rsplit("\n", 2)[0]
    # A results file of other settings is not mixed in.
    with pytest.raises(SystemExit, match="not"):
        bench.main(["--kinds", "house", "--layouts", "2", "--builtin", "--robots", "3", "--until", "20",
                    "--results", str(results), "--resume"])


def test_layout_ids_and_the_seed_list():
    assert bench._parse_ids("1-3,7") == [1, 2, 3, 7]
    assert bench.layout_ids(["house", "office"], [1, 2], ["office"]) == \
        ["house:1", "house:2", "office:1", "office:2", "office"]
    assert bench.scenario_path("house") == "house"
