"""relaymap/plots.py: a sweep's plots are drawn from its summary.csv, valid runs only in the means."""
import csv
import json

import cv2
import pytest

from relaymap import plots, sweep
from relaymap.thesis import THESIS


def _result(completion, ok=True, bytes_by_type=None):
    return {
        "scenario": "house", "end_reason": "no frontiers left", "iterations": 2, "completion_pct": completion,
        "completion_per_iteration": [30.0, completion - 2], "sim_time_s": 200.0, "wall_time_s": 50.0,
        "iteration_log": [{"iteration": 1, "t": 2.0, "frontiers": 4, "choices": {}},
                          {"iteration": 1, "t": 80.0, "frontiers": -1, "choices": {}},
                          {"iteration": 2, "t": 81.0, "frontiers": 3, "choices": {}},
                          {"iteration": 2, "t": 190.0, "frontiers": -1, "choices": {}}],
        "bytes_by_type": bytes_by_type if bytes_by_type is not None else {"map": 50_000, "beacon": 4_000, "ack": 800},
        "outcome": {"ok": ok, "problems": [] if ok else ["robot2 exited with code 1"]},
    }


def _sweep_dir(tmp_path, runs, bound=None):
    """A sweep's folder as relaymap sweep leaves it: each run's result.json and summary.csv (optionally
    with a bound_pct column, as a later summary.csv will have)."""
    rows = []
    for run, res in runs:
        (tmp_path / run.name).mkdir()
        (tmp_path / run.name / "result.json").write_text(json.dumps(res))
        rows.append(sweep.row(run, res))
    if bound is None:
        sweep.write_summary(tmp_path / "summary.csv", rows)
    else:
        with open(tmp_path / "summary.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=sweep.COLUMNS + ["bound_pct"])
            w.writeheader()
            w.writerows([r | {"bound_pct": bound[(r["robots"], r["range_m"])]} for r in rows])
    return tmp_path


RUNS = [(sweep.Run(2, 3.0, 1), _result(80.0)), (sweep.Run(2, 3.0, 2), _result(90.0)),
        (sweep.Run(2, 4.0, 1), _result(95.0, bytes_by_type={"map": 70_000, "choice": 500})),
        (sweep.Run(2, 4.0, 2), _result(10.0, ok=False)),  # failed: out of the means
        (sweep.Run(3, 3.0, 1), _result(97.0))]


def _by_gid(fig, gid):
    (ax,) = fig.axes
    found = [a for a in ax.get_children() if a.get_gid() == gid]
    assert len(found) == 1, gid
    return found[0]


def test_completion_against_range_is_the_csvs_mean_and_span_over_valid_seeds(tmp_path):
    d = _sweep_dir(tmp_path, RUNS)
    # edit summary.csv by hand: the plot must show the file's value, not what the runs said
    rows = list(csv.DictReader(open(d / "summary.csv")))
    rows[0]["completion_pct"] = "70.5"
    with open(d / "summary.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=sweep.COLUMNS)
        w.writeheader()
        w.writerows(rows)
    fig = plots.figures(d)["completion_vs_range"]
    two = _by_gid(fig, "mean_n2")
    assert list(two.get_xdata()) == [3.0, 4.0]
    assert list(two.get_ydata()) == [pytest.approx((70.5 + 90.0) / 2), 95.0]  # the failed 10 % is not in it
    assert list(_by_gid(fig, "mean_n3").get_ydata()) == [97.0]
    failed = _by_gid(fig, "failed")
    assert (list(failed.get_xdata()), list(failed.get_ydata())) == ([4.0], [10.0])
    # the thesis's house values (the scenario is read from the runs' result.json) for the swept team sizes
    thesis = _by_gid(fig, "thesis_n2")
    assert list(thesis.get_ydata()) == [THESIS["house"][(2, r)][1] for r in (2, 3, 4, 5)]
    assert not [a for a in fig.axes[0].get_children() if str(a.get_gid()).startswith("bound")]  # no column, no bound


def test_the_bound_is_drawn_when_summary_csv_has_it_and_no_thesis_for_other_scenarios(tmp_path):
    d = _sweep_dir(tmp_path, RUNS, bound={(2, 3.0): 99.0, (2, 4.0): 100.0, (3, 3.0): 100.0})
    fig = plots.figures(d, scenario="corridor")["completion_vs_range"]
    assert list(_by_gid(fig, "bound_n2").get_ydata()) == [99.0, 100.0]
    assert not [a for a in fig.axes[0].get_children() if str(a.get_gid()).startswith("thesis")]


def test_radio_bytes_by_type_are_the_csvs_columns_stacked(tmp_path):
    d = _sweep_dir(tmp_path, RUNS)
    fig = plots.figures(d)["radio_by_type"]
    bars = {c.get_label(): [p.get_height() for p in c] for c in fig.axes[0].containers}
    rows = [r for r in csv.DictReader(open(d / "summary.csv")) if r["status"] == "ok"]
    n2r4 = [r for r in rows if (r["robots"], r["range_m"]) == ("2", "4.0")]
    assert float(n2r4[0]["bytes_map"]) == 70_000
    # cells in order n2 3 m, n2 4 m, n3 3 m; kB; the failed run is not in the mean
    assert bars["map"] == pytest.approx([50.0, 70.0, 50.0]) and bars["choice"] == pytest.approx([0.0, 0.5, 0.0])
    assert bars["ack"] == pytest.approx([0.8, 0.0, 0.8]) and "passdown" not in bars  # nobody sent one


def test_completion_against_sim_time_follows_the_iterations_of_each_valid_run(tmp_path):
    d = _sweep_dir(tmp_path, RUNS)
    fig = plots.figures(d)["completion_vs_time"]
    line = _by_gid(fig, "n2_r3_s2")
    assert list(line.get_xdata()) == [0.0, 80.0, 190.0, 200.0]
    assert list(line.get_ydata()) == [0.0, 30.0, 88.0, 90.0]
    assert not [a for a in fig.axes[0].get_children() if a.get_gid() == "n2_r4_s2"]  # the failed run


def test_the_plots_are_written_as_images_and_an_empty_sweep_still_draws(tmp_path):
    (tmp_path / "a").mkdir()
    d = _sweep_dir(tmp_path / "a", RUNS)
    paths = plots.write_plots(d)
    assert [p.name for p in paths] == [f"{n}.png" for n in plots.NAMES]
    for p in paths:
        img = cv2.imread(str(p))
        assert img is not None and img.shape[0] > 300 and img.shape[1] > 400
    empty = tmp_path / "b"
    empty.mkdir()
    sweep.write_summary(empty / "summary.csv", [])
    assert all(cv2.imread(str(p)) is not None for p in plots.write_plots(empty))
