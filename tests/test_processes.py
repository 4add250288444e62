"""Process management: Ctrl-C leaves no orphans; a crashed robot or central is restarted and stays on record."""
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

from relaymap.launcher import free_port
from test_integration import corridor_scenario

ROOT = Path(__file__).resolve().parents[1]


def _pids(pattern: str) -> list[int]:
    out = subprocess.run(["pgrep", "-f", pattern], capture_output=True, text=True).stdout
    return [int(p) for p in out.split() if int(p) != os.getpid()]


def _start(tmp_path, port, *extra):
    scenario = corridor_scenario(tmp_path)
    return subprocess.Popen(
        [sys.executable, "-m", "relaymap.cli", "run", "--scenario", str(scenario), "--robots", "2", "--range", "3",
         "--out", str(tmp_path / "out"), "--port", str(port), *extra],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _wait_for(proc, text, timeout=120):
    deadline = time.monotonic() + timeout
    lines = []
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if text in line:
            return lines
    raise AssertionError(f"{text!r} never appeared:\n{''.join(lines)}")


def test_ctrl_c_stops_every_process(tmp_path):
    port = free_port()
    proc = _start(tmp_path, port, "--rtf", "1")  # slow enough to interrupt mid-run
    _wait_for(proc, "world: waiting for central")
    deadline = time.monotonic() + 30
    while len(_pids(f"127.0.0.1:{port}")) < 4 and time.monotonic() < deadline:
        time.sleep(0.2)
    time.sleep(2.0)
    assert len(_pids(f"127.0.0.1:{port}")) >= 4  # world, central, two robots
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130
    assert "interrupted" in out
    time.sleep(0.5)
    assert _pids(f"127.0.0.1:{port}") == []


def _kill_mid_run(tmp_path, who: str, at_sim_s: float = 10.0):
    """A lockstep run with ``who`` (a process's command-line start, e.g. "agents --id 2") killed once the
    launcher reports ``at_sim_s`` of sim time, so where the kill lands in the run does not depend on how
    busy the machine is; returns (exit code, what the launcher printed, result.json), after checking no
    process is left."""
    port = free_port()
    proc = _start(tmp_path, port, "--max-sim-time", "120")
    lines = _wait_for(proc, "world: waiting for central")
    while True:
        line = proc.stdout.readline()
        assert line, "the run ended before the kill:\n" + "".join(lines)
        lines.append(line)
        sim = re.match(r"progress: .*\| sim +([0-9.]+)", line)  # the launcher's plain progress line
        if sim and float(sim.group(1)) >= at_sim_s:
            break
    victims = _pids(f"{who} --connect tcp/127.0.0.1:{port}")
    assert victims
    for pid in victims:
        os.kill(pid, signal.SIGKILL)
    rest, _ = proc.communicate(timeout=600)
    assert _pids(f"127.0.0.1:{port}") == []
    return proc.returncode, "".join(lines) + rest, json.loads((tmp_path / "out" / "result.json").read_text())


def test_a_crashed_robot_is_restarted_and_the_crash_stays_on_record(tmp_path):
    code, out, result = _kill_mid_run(tmp_path, "agents --id 2")
    assert code == 3, out  # the run went on, but its figures are not a clean run's
    assert "robot2 exited with code -9; restarting it from its saved state (1 of 3)" in out
    assert result["iterations"] >= 1
    assert result["outcome"] == {"ok": False, "problems": ["robot2 exited with code -9"]}
    assert result["supervision"] == {"robot2": {"crashes": [-9], "fault_kills": 0, "lost": False}}


def test_a_crashed_central_is_restarted_and_the_run_goes_on(tmp_path):
    code, out, result = _kill_mid_run(tmp_path, "central")
    assert code == 3, out
    assert "central exited with code -9; restarting it from its saved state" in out
    assert result["end_reason"] != "central is gone"
    assert "central exited with code -9" in result["outcome"]["problems"]
    assert (tmp_path / "out" / "map.yaml").exists()  # the restarted central wrote it


def test_a_run_the_world_caps_is_judged_on_central_s_final_map(tmp_path):
    """At the sim-time cap the world ends the run, not central: central still hands in its final merged
    map (result.json's completion and map quality are that map's, and OUT/map.yaml is written), so a
    capped run is not judged on the map of its last finished iteration."""
    from mapcore.mapio import load_map
    from world import evaluate
    from world.scenario import load_scenario

    p = _start(tmp_path, free_port(), "--max-sim-time", "25")
    out, _ = p.communicate(timeout=300)
    assert p.returncode == 0, out
    res = json.loads((tmp_path / "out" / "result.json").read_text())
    assert res["end_reason"] == "sim time cap 25 s"
    grid, meta = load_map(tmp_path / "out" / "map.yaml")
    sc = load_scenario(str(tmp_path / "corridor.yaml"), robots=2, range_m=3.0)
    complete = evaluate.complete_mask_cached(sc.name, sc.grid, sc.meta, sc.source, sc.robot.radius,
                                             range_max=sc.lidar.range_max)
    assert res["completion_pct"] == round(evaluate.completion_pct(grid, meta, complete, sc.meta), 2) > 0
    assert res["completion_pct"] >= max(res["completion_per_iteration"] or [0.0])
    assert res["map_quality"] == evaluate.map_quality(grid, meta, sc.grid, sc.meta)
