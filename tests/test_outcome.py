"""A run's verdict (relaymap.outcome) and what a sweep makes of it."""
from relaymap import sweep
from relaymap.outcome import judge


def test_a_run_that_ends_by_itself_is_valid():
    for reason in ("no frontiers left", "every robot defaulted to its start"):
        assert judge(reason, {}, set()).ok


def test_a_cap_is_valid_only_when_the_user_gave_it():
    assert judge("sim time cap 25 s", {}, {"--max-sim-time"}).ok
    assert judge("iteration cap 8", {}, {"--max-iterations"}).ok
    capped = judge("sim time cap 3600 s", {}, {"--max-iterations"})
    assert not capped.ok and "--max-sim-time" in capped.problems[0]
    assert not judge("iteration cap 40", {}, set()).ok


def test_a_crash_or_a_lost_central_is_a_failure_whatever_the_end():
    crashed = judge("no frontiers left", {"robot2": -9, "central": 1}, set())
    assert not crashed.ok
    assert crashed.problems == ["central exited with code 1", "robot2 exited with code -9"]
    gone = judge("central is gone", {}, set())
    assert not gone.ok and "central is gone" in gone.problems[0]
    assert not judge(None, {}, set()).ok


def _result(outcome=None):
    r = {"iterations": 3, "completion_pct": 50.0, "end_reason": "central is gone"}
    if outcome is not None:
        r["outcome"] = outcome
    return r


def test_a_sweep_row_carries_the_verdict():
    bad = sweep.row(sweep.Run(2, 3.0, 1), _result({"ok": False, "problems": ["central exited with code -9"]}), 3)
    assert bad["status"] == "failed" and bad["problems"] == "central exited with code -9"
    good = sweep.row(sweep.Run(2, 3.0, 2), _result({"ok": True, "problems": []}), 0)
    assert good["status"] == "ok" and good["problems"] == ""
    no_verdict = sweep.row(sweep.Run(2, 3.0, 3), _result(), 1)
    assert no_verdict["status"] == "failed" and "code 1" in no_verdict["problems"]
