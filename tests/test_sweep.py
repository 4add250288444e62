"""relaymap sweep: seeds and combinations, the summary's arithmetic, and a real two-run sweep."""
import csv
import json
import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from relaymap import sweep
from test_integration import corridor_scenario

ROOT = Path(__file__).resolve().parents[1]


def test_seeds_take_lists_and_ranges_and_bad_ones_are_named():
    assert sweep.parse_seeds(["1", "3-5", "4", "0"]) == [1, 3, 4, 5, 0]
    for bad in ("x", "5-3", "-1", "2-"):
        with pytest.raises(ValueError, match=repr(bad)):
            sweep.parse_seeds([bad])


def test_plan_covers_every_combination_once():
    runs = sweep.plan([2, 3], [3.0, 4.5], [1, 2])
    assert len(runs) == len(set(runs)) == 8
    assert runs[0] == sweep.Run(2, 3.0, 1) and runs[-1] == sweep.Run(3, 4.5, 2)
    assert len({r.name for r in runs}) == 8 and runs[1].name == "n2_r3_s2"


def _result(completion, occ, rmse, hops=2):
    return {"end_reason": "done", "iterations": 5, "completion_pct": completion, "sim_time_s": 100.0,
            "wall_time_s": 10.0, "map_quality": {"occupied_precision": occ, "free_precision": 0.99},
            "ate": {"1": {"rmse_m": rmse, "max_m": 2 * rmse}, "2": {"rmse_m": rmse / 2, "max_m": rmse}},
            "radio": {"max_hops": hops, "dropped_range": 7, "relayed": 3}, "rejected_frames": {"0": 1, "1": 2}}


def test_rows_and_summary_take_the_worst_robot_and_the_worst_seed():
    rows = [sweep.row(sweep.Run(2, 3.0, 1), _result(90.0, 0.96, 0.04)),
            sweep.row(sweep.Run(2, 3.0, 2), _result(80.0, 0.98, 0.02, hops=3)),
            sweep.row(sweep.Run(3, 3.0, 1), _result(95.0, None, 0.01))]
    assert rows[0]["worst_ate_rmse_m"] == 0.04 and rows[0]["worst_ate_max_m"] == 0.08
    assert rows[0]["rejected_frames"] == 3 and list(rows[0]) == sweep.COLUMNS
    two, three = sweep.summarize(rows)
    assert (two["robots"], two["runs"]) == (2, 2)
    assert two["completion_pct_mean"] == 85.0 and two["completion_pct_worst"] == 80.0
    assert two["occupied_precision_mean"] == 0.97 and two["occupied_precision_worst"] == 0.96
    assert two["worst_ate_rmse_m_worst"] == 0.04 and two["radio_max_hops_worst"] == 3
    assert three["occupied_precision_mean"] is None  # a run without a merged map has no figure, not a zero


def test_a_sweep_runs_each_combination_as_a_real_run_and_summarises_them(tmp_path):
    scenario = corridor_scenario(tmp_path)
    out = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "relaymap.cli", "sweep", "--scenario", str(scenario), "--robots", "2",
           "--range", "3", "--seeds", "1-2", "--jobs", "2", "--max-sim-time", "25", "--teammate-fixes", "off",
           "--out", str(out)]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, p.stdout + p.stderr
    rows = list(csv.DictReader(open(out / "summary.csv")))
    assert [(r["robots"], r["range_m"], r["seed"]) for r in rows] == [("2", "3.0", "1"), ("2", "3.0", "2")]
    for r in rows:
        res = json.loads((out / f"n2_r3_s{r['seed']}" / "result.json").read_text())
        assert res["seed"] == int(r["seed"]) and res["robots"] == 2
        assert res["settings"]["slam"]["teammate_fixes"] is False  # the override reached every run
        assert res["sim_time_s"] <= 25.5 and float(r["completion_pct"]) == res["completion_pct"] > 0
        assert (out / f"n2_r3_s{r['seed']}" / "logs" / "robot2.log").exists()  # real processes, logged
        assert int(r["bytes_map"]) == res["bytes_by_type"]["map"] > 0
        # the cell's reach bound, and the completion as a share of it
        assert 0 < float(r["completion_pct"]) <= float(r["bound_pct"]) <= 100.0
        assert float(r["completion_of_bound_pct"]) == pytest.approx(
            100.0 * res["completion_pct"] / float(r["bound_pct"]), abs=0.01)
        # the world's progress reports, parsed and printed as plain lines (run.log is not a terminal)
        assert "progress: iteration 0 | coverage " in (out / f"n2_r3_s{r['seed']}" / "run.log").read_text()
        assert " of 25 s | wall " in (out / f"n2_r3_s{r['seed']}" / "run.log").read_text()
    assert "2 robots, 3 m, 2 runs" in p.stdout and "reach bounds" in p.stdout and "% bound (" in p.stdout
    (bound_line,) = [a for a in ax_children(out) if a.get_gid() == "bound_n2"]
    assert list(bound_line.get_ydata()) == [pytest.approx(float(rows[0]["bound_pct"]))]
    assert "sweep: run 1/2 done: n2_r3_s" in p.stdout and "sweep: run 2/2 done: n2_r3_s" in p.stdout
    # the plots, drawn from summary.csv: valid images, and the plotted mean is the CSV's
    from relaymap import plots

    for name in plots.NAMES:
        assert cv2.imread(str(out / "plots" / f"{name}.png")) is not None, name
    (ax,) = plots.figures(out)["completion_vs_range"].axes
    (mean,) = [a for a in ax.get_children() if a.get_gid() == "mean_n2"]
    assert list(mean.get_ydata()) == [pytest.approx(sum(float(r["completion_pct"]) for r in rows) / 2)]
    # --resume reads what is there instead of running it again
    again = subprocess.run(cmd + ["--resume"], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert again.returncode == 0 and again.stdout.count("kept from an earlier sweep") == 2


def ax_children(out):
    from relaymap import plots

    (ax,) = plots.figures(out)["completion_vs_range"].axes
    return ax.get_children()


def test_a_bad_sweep_value_names_the_flag(tmp_path):
    p = subprocess.run([sys.executable, "-m", "relaymap.cli", "sweep", "--seeds", "3-1"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "--seeds" in p.stderr
    p = subprocess.run([sys.executable, "-m", "relaymap.cli", "sweep", "--robots", "0"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "--robots" in p.stderr


def test_a_stopped_sweep_stops_its_runs_and_leaves_no_process(tmp_path):
    import os
    import signal
    import time

    scenario = corridor_scenario(tmp_path)
    out = tmp_path / "stopped"
    p = subprocess.Popen([sys.executable, "-m", "relaymap.cli", "sweep", "--scenario", str(scenario), "--robots", "2",
                          "--range", "3", "--seeds", "1-3", "--out", str(out)], cwd=ROOT,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)

    def children():
        ps = subprocess.run(["pgrep", "-f", str(out)], capture_output=True, text=True).stdout.split()
        return [int(x) for x in ps if int(x) != os.getpid()]

    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not (out / "n2_r3_s1" / "logs" / "robot2.log").exists():
        time.sleep(0.2)
    assert children(), "the first run never started"
    time.sleep(2.0)
    p.send_signal(signal.SIGTERM)
    text, _ = p.communicate(timeout=90)
    assert p.returncode == 130, text
    assert "interrupted" in text
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and children():
        time.sleep(0.5)
    assert not children(), "processes of the stopped sweep are still running"


def test_a_run_that_does_not_end_normally_is_marked_failed(tmp_path):
    """A run that hits the scenario's own sim-time cap (no --max-sim-time given) did not finish: relaymap
    run exits 3, and the sweep keeps its row marked failed and leaves it out of the summary."""
    import yaml

    scenario = corridor_scenario(tmp_path)
    doc = yaml.safe_load(scenario.read_text())
    doc["limits"]["max_sim_time_s"] = 15
    scenario.write_text(yaml.safe_dump(doc))
    out = tmp_path / "sweep"
    p = subprocess.run([sys.executable, "-m", "relaymap.cli", "sweep", "--scenario", str(scenario), "--robots", "2",
                        "--range", "3", "--seeds", "1", "--teammate-fixes", "off", "--out", str(out)],
                       cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert p.returncode == 1, p.stdout + p.stderr
    (r,) = list(csv.DictReader(open(out / "summary.csv")))
    assert r["status"] == "failed" and "sim time cap 15 s" in r["problems"]
    assert "0 of 1 runs valid" in p.stdout and "FAILED n2_r3_s1" in p.stdout
    assert json.loads((out / "n2_r3_s1" / "result.json").read_text())["outcome"]["ok"] is False
