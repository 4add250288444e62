"""The operator's console: world/operator.py on its own, and relaymap ctl on a live run (real processes)."""
import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from relaymap.launcher import free_port
from test_integration import corridor_scenario
from world.operator import OperatorConsole, RunView

ROOT = Path(__file__).resolve().parents[1]


def view(t=12.5, tick=125, ended=None, holds=(None, None)):
    return RunView("corridor", t, tick, 2, 40.0, [1, 2], [1, 2], ended, *holds)


class WallClock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_pause_holds_resume_releases_and_the_held_time_is_on_record():
    clock = WallClock()
    c = OperatorConsole(clock)
    assert c.handle("pause", view()).paused and c.paused
    clock.now += 30.0
    assert c.held_s() == pytest.approx(30.0)
    again = c.handle("pause", view())
    assert again.ok and "already paused" in again.detail
    r = c.handle("resume", view())
    assert r.ok and not r.paused and not c.paused
    clock.now += 5.0
    assert c.record()["paused_wall_s"] == pytest.approx(30.0)
    assert [x["command"] for x in c.record()["commands"]] == ["pause", "pause", "resume"]
    assert c.record()["commands"][0]["tick"] == 125


def test_a_pause_during_a_tick_says_the_clock_holds_at_its_end():
    c = OperatorConsole(WallClock())
    s = c.handle("pause", view(t=12.5, tick=125, holds=(12.6, 126)))
    assert s.ok and "holds at sim 12.6 s (tick 126)" in s.detail
    again = c.handle("pause", view(t=12.6, tick=126))
    assert "already paused" in again.detail and "12.6 s (tick 126)" in again.detail
    assert "holds at sim 30.0 s (tick 300)" in OperatorConsole(WallClock()).handle("pause", view(30.0, 300)).detail


def test_home_is_pending_until_handed_on_then_reported_once():
    c = OperatorConsole(WallClock())
    s = c.handle("home", view())
    assert s.ok and c.home_pending and s.home_at_s is None
    c.home_sent(12.6)
    assert not c.home_pending and c.record()["home_at_s"] == 12.6
    again = c.handle("home", view())
    assert again.ok and "already sent home" in again.detail and not c.home_pending


def test_status_is_not_recorded_and_a_finished_run_takes_no_command():
    c = OperatorConsole(WallClock())
    s = c.handle("status", view())
    assert s.ok and s.iteration == 2 and s.live == [1, 2] and s.coverage_pct == 40.0
    assert c.record()["commands"] == []
    over = c.handle("pause", view(ended="no frontiers left"))
    assert not over.ok and "over" in over.detail and not c.paused
    bad = c.handle("reboot", view())
    assert not bad.ok and "unknown command" in bad.detail


def ctl(port, cred, action, timeout=60):
    p = subprocess.run([sys.executable, "-m", "relaymap.cli", "ctl", action, "--port", str(port),
                        "--credentials", str(cred)], cwd=ROOT, capture_output=True, text=True, timeout=timeout)
    return p.returncode, p.stdout + p.stderr


def sim_time(text):
    return float(text.split("sim ", 1)[1].split(" s", 1)[0])


def test_ctl_pauses_resumes_reports_and_sends_a_live_run_home(tmp_path):
    scenario = corridor_scenario(tmp_path)
    out, port = tmp_path / "out", free_port()
    run = subprocess.Popen([sys.executable, "-m", "relaymap.cli", "run", "--scenario", str(scenario), "--robots", "2",
                            "--range", "3", "--seed", "1", "--out", str(out), "--port", str(port)],
                           cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    cred = out / "credentials" / "operator.cred"
    try:
        # the run is under way once the sim clock has passed 20 s (maps in, the first iteration started)
        deadline = time.monotonic() + 180
        rc, text = 1, ""
        while time.monotonic() < deadline:
            if cred.exists():
                rc, text = ctl(port, cred, "status")
                if rc == 0 and sim_time(text) > 20.0:
                    break
            time.sleep(1.0)
        assert rc == 0 and sim_time(text) > 20.0, text
        assert "running" in text and "live robots 1, 2 of 2" in text

        # a robot's credentials are not the operator's: refused before anything is sent
        rc_robot, text_robot = ctl(port, out / "credentials" / "robot1.cred", "status")
        assert rc_robot == 2 and "not operator's" in text_robot

        rc, text = ctl(port, cred, "pause")
        assert rc == 0 and "the clock holds at sim" in text, text
        holds = float(text.split("holds at sim ")[1].split()[0])
        # a tick already under way when the pause came still ends (the clock is held between ticks,
        # world/server.py); the reply gives where it holds, and the status shows it once that tick is over
        for _ in range(20):
            _, first = ctl(port, cred, "status")
            if sim_time(first) >= holds:
                break
            time.sleep(0.5)
        assert sim_time(first) == holds and "paused" in first, (text, first)
        time.sleep(4.0)
        _, second = ctl(port, cred, "status")
        assert "paused" in second and sim_time(first) == sim_time(second)  # the clock is held

        rc, text = ctl(port, cred, "resume")
        assert rc == 0 and "resumed" in text
        time.sleep(4.0)
        _, third = ctl(port, cred, "status")
        assert "running" in third and sim_time(third) > sim_time(second)

        rc, text = ctl(port, cred, "home")
        assert rc == 0 and "goes home" in text, text
        stdout, _ = run.communicate(timeout=600)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
    assert run.returncode == 0, stdout
    r = json.loads((out / "result.json").read_text())
    assert r["end_reason"] == "sent home by the operator"
    op = r["operator"]
    assert [c["command"] for c in op["commands"]] == ["pause", "resume", "home"]
    assert all(c["ok"] for c in op["commands"])
    assert op["home_at_s"] >= op["commands"][-1]["t"]
    assert op["paused_wall_s"] >= 4.0
    assert r["wall_time_s"] > 0
    for robot, d in op["distance_from_start_m"].items():
        assert d < 0.6, (robot, d)  # back at its start (arrival tolerance and footprint)


def test_ctl_checks_its_zenoh_config_and_its_credentials_before_it_connects(tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text('{ mode: "peer" }')
    p = subprocess.run([sys.executable, "-m", "relaymap.cli", "ctl", "status", "--port", "7", "--zenoh-config",
                        str(bad)], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "--zenoh-config" in p.stderr and "mode" in p.stderr
    p = subprocess.run([sys.executable, "-m", "relaymap.cli", "ctl", "reboot", "--port", "7"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "invalid choice" in p.stderr
