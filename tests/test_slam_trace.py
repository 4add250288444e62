"""bench/slam_trace.py: the per-scan trace agrees with the replay, and judged corrections are classified."""
from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "bench"))

import bench_slam_team as team  # noqa: E402
import slam_trace  # noqa: E402


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    return team.record(tmp_path_factory.mktemp("trace") / "house.npz", "house", 2, 4.0, 1, until_s=25.0)


def test_trace_errors_are_the_replays_in_the_world_frame(recording):
    d = np.load(recording)
    rows = list(slam_trace.replay_robot(d, 1, {}))
    res = team.replay(recording, {})
    assert len(rows) == res["robots"][1]["scans"]
    rmse = math.sqrt(np.mean([ex * ex + ey * ey for ex, ey in (r["err"] for r in rows)]))
    assert rmse == pytest.approx(res["robots"][1]["rmse_m"], abs=1e-4)  # a rotation keeps the lengths
    # The true positions are world positions: the first is the robot's start in the scenario.
    assert rows[0]["at"] == pytest.approx(tuple(d["r1_start"][:2]), abs=1e-9)
    assert any(r["inserted"] for r in rows) and rows[-1]["reason"] in ("ok", "degenerate", "low_score")
    assert "err (" in slam_trace.format_row(rows[-1])


def test_corrections_are_classified_by_the_error_they_leave(recording):
    rows = slam_trace.corrections(np.load(recording), {"match.jump_min_m": 0.005})
    assert rows, "a short house run still proposes some corrections of 5 mm or more"
    for r in rows:
        grew, shrank = r["error_after_m"] > r["error_before_m"] + 0.01, r["error_after_m"] < r["error_before_m"] - 0.01
        assert r["class"] == ("wrong" if grew else "right" if shrank else "-")
        assert r["size_m"] >= 0.005 and r["robot"] in (1, 2)
    lines = slam_trace.summary(rows)
    assert lines[0].startswith("right: ") and lines[1].startswith("wrong: ")


def test_bad_arguments_name_the_field(recording, tmp_path, capsys):
    with pytest.raises(SystemExit):
        slam_trace.main([str(tmp_path / "missing.npz")])
    assert "recording: no such file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        slam_trace.main([str(recording), "--robot", "7"])
    assert "--robot: 7 is not in the recording" in capsys.readouterr().err
