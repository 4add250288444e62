"""Faults (world/faults.py): the spec, the schedule, and real runs in which a robot dies and central restarts."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from relaymap.launcher import free_port
from relaymap.outcome import NORMAL_ENDS
from test_integration import corridor_scenario
from world.faults import FaultError, FaultSchedule, parse, parse_request, request

ROOT = Path(__file__).resolve().parents[1]


def test_fault_specs_parse_and_bad_ones_say_why():
    f = parse("kill:robot2@120s", robots=3)
    assert (f.action, f.node, f.at_s, f.at_iteration, f.down_s) == ("kill", 2, 120.0, None, None)
    assert parse("stop:robot2@200s+40s", 3).down_s == 40.0
    c = parse("kill:central@iteration2", 3)
    assert (c.node, c.at_iteration, c.down_s) == (0, 2, 10.0)  # central is restarted by its supervisor
    assert parse("restart:robot1@5.5s+3s", 3).spec() == "restart:robot1@5.5s+3s"
    for bad, why in [("kill:robot4@1s", "no robot 4"), ("stop:robot1@1s", "needs its length"),
                     ("kill:robot1@1s+5s", "stays lost"), ("nap:robot1@1s", "must be one of"),
                     ("kill:robot1@soon", "ACTION:NODE@WHEN"), ("kill:central@iteration0", "count from 1")]:
        with pytest.raises(FaultError, match=why):
            parse(bad, robots=3)


def test_the_schedule_fires_each_fault_once_and_brings_nodes_back_on_time():
    sched = FaultSchedule([parse("stop:robot1@2s+3s"), parse("kill:central@iteration2+1s"), parse("kill:robot2@9s")])
    assert sched.due(1.9, 1) == []
    assert [f.spec() for f in sched.due(2.0, 1)] == ["stop:robot1@2s+3s"]
    assert sched.held_out() == {1}
    assert [f.node for f in sched.due(3.0, 2)] == [0]
    assert sched.held_out() == {0, 1}
    assert [f.node for f in sched.back(4.0)] == [0] and sched.held_out() == {1}
    assert [f.node for f in sched.back(5.0)] == [1] and sched.held_out() == set()
    assert [f.node for f in sched.due(9.0, 3)] == [2] and sched.held_out() == set()  # lost for good
    assert sched.due(20.0, 9) == [] and sched.back(20.0) == []


def test_a_request_line_round_trips_and_other_lines_are_not_requests():
    line = request(7, "kill", parse("kill:central@iteration2"))
    req = parse_request(line)
    assert req["id"] == 7 and req["node"] == 0 and req["signal"] == "kill" and req["restart"] is True
    assert parse_request("progress: iteration 2 | coverage 40 %") is None
    assert parse_request('@fault {"id": "x"}') is None


def _run(tmp_path, *extra, timeout=600):
    scenario = corridor_scenario(tmp_path)
    p = subprocess.run([sys.executable, "-m", "relaymap.cli", "run", "--scenario", str(scenario), "--robots", "2",
                        "--range", "3", "--seed", "1", "--out", str(tmp_path / "out"), "--port", str(free_port()),
                        *extra], cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    result = json.loads((tmp_path / "out" / "result.json").read_text())
    return p, result


def _assert_robot1_lost_for_good(r):
    outage = r["faults"]["outages"][0]
    assert outage["node"] == "1" and outage["how"] == "fault kill:robot1@iteration2"
    assert outage["back_at_s"] is None
    assert 0 < outage["noticed"]["central"]["after_s"] <= 5.0 and outage["noticed"]["2"]["after_s"] <= 5.0
    assert r["supervision"] == {"robot1": {"crashes": [], "fault_kills": 1, "lost": True}}
    later = [it for it in r["iteration_log"] if it["iteration"] > 2 and it["frontiers"] == -1]
    assert later and all(set(it["choices"]) <= {"2"} for it in later)  # the dead robot is in no later iteration
    if r["end_reason"] in NORMAL_ENDS:  # at the cap, the survivor may be out of reach with maps on board
        assert r["delivery"]["2"]["maps"]["lost"] == 0 and r["delivery"]["2"]["completions"]["lost"] == 0
    return outage


def test_a_robot_killed_in_a_relay_tree_iteration_is_noticed_and_strands_nobody(tmp_path):
    # the survivor maps the corridor alone, beyond its chain and back, for longer than the scenario's cap
    p, r = _run(tmp_path, "--fault", "kill:robot1@iteration2", "--max-sim-time", "600")
    assert p.returncode == 0, p.stdout + p.stderr  # a fault is part of the experiment, not a failure
    outage = _assert_robot1_lost_for_good(r)
    assert outage["replans"] == []  # every robot was handed its own post: nothing to re-plan around
    assert r["end_reason"] in NORMAL_ENDS or r["end_reason"] == "sim time cap 600 s"
    assert r["completion_pct"] > 60.0


def test_a_robot_killed_holding_the_thesis_frontier_list_is_replanned_around(tmp_path):
    p, r = _run(tmp_path, "--policy", "thesis", "--fault", "kill:robot1@iteration2", "--max-sim-time", "600")
    assert p.returncode == 0, p.stdout + p.stderr
    outage = _assert_robot1_lost_for_good(r)
    assert outage["replans"] and "robots [2] handed what robot 1 was" in outage["replans"][0]
    assert r["end_reason"] in NORMAL_ENDS or r["end_reason"] == "sim time cap 600 s"


def test_central_killed_is_restarted_from_its_saved_state_and_the_run_completes(tmp_path):
    p, r = _run(tmp_path, "--fault", "kill:central@iteration2+5s")
    assert p.returncode == 0, p.stdout + p.stderr
    assert "restarting it from its saved state" in p.stdout
    outage = r["faults"]["outages"][0]
    assert outage["node"] == "central" and outage["back_at_s"] == pytest.approx(outage["down_at_s"] + 5.0, abs=0.15)
    assert r["supervision"]["central"] == {"crashes": [], "fault_kills": 1, "lost": False}
    assert r["iterations"] >= 3 and (tmp_path / "out" / "map.yaml").exists()
    assert r["end_reason"] in NORMAL_ENDS
    for robot in ("1", "2"):
        assert r["delivery"][robot]["maps"]["lost"] == 0, r["delivery"]


def test_a_bad_fault_stops_before_anything_starts(tmp_path):
    cases = [
        (["relaymap.cli", "run", "--scenario", "house", "--robots", "3", "--fault", "kill:robot5@10s"],
         "argument --fault: fault 'kill:robot5@10s': there is no robot 5 (robots are 1..3)"),
        (["relaymap.cli", "sweep", "--scenario", "house", "--robots", "2", "3", "--fault", "kill:robot3@10s",
          "--out", str(tmp_path / "sw")], "there is no robot 3 (robots are 1..2)"),
        (["relaymap.cli", "inprocess", "--scenario", "house", "--fault", "kill:robot1@5s"],
         "faults signal processes; use relaymap run"),
        (["world", "--scenario", "house", "--no-auth", "--fault", "kill:robot1@5s"], "faults need a supervisor"),
    ]
    for argv, message in cases:
        p = subprocess.run([sys.executable, "-m", *argv], cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert p.returncode == 2 and message in p.stderr, (argv, p.stderr)
    assert not (tmp_path / "sw").exists()


def test_a_scenario_s_faults_are_parsed_and_a_bad_one_is_named(tmp_path):
    import yaml

    from world.scenario import ScenarioError, load_scenario

    path = corridor_scenario(tmp_path)
    doc = yaml.safe_load(path.read_text())
    doc["faults"] = ["kill:robot2@30s", "stop:robot1@10s+5s"]
    path.write_text(yaml.safe_dump(doc))
    sc = load_scenario(str(path))
    assert [f.spec() for f in sc.faults] == ["kill:robot2@30s", "stop:robot1@10s+5s"]
    assert sc.to_dict()["faults"] == ["kill:robot2@30s", "stop:robot1@10s+5s"]
    doc["faults"] = ["kill:robot2@30s", "kill:robot9@1s"]
    path.write_text(yaml.safe_dump(doc))
    with pytest.raises(ScenarioError, match=r"faults\[1\]: fault 'kill:robot9@1s': there is no robot 9"):
        load_scenario(str(path))
    with pytest.raises(ScenarioError, match=r"faults\[0\]: .*there is no robot 2"):
        load_scenario(str(path), robots=1)
