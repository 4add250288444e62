"""Start-up waits tied to the world's signs of life: protocol/patience.py, world/startup.py, and the
launcher's supervisor stopping the run when a node gives up (relaymap/supervisor.py)."""
import threading
import time

from protocol.codec import decode
from protocol.messages import Starting
from protocol.patience import EXIT_GAVE_UP, Patience
from relaymap.supervisor import Supervisor
from world.startup import NodeWait, Reporter, StartupStatus


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self):
        return self.t


def test_patience_runs_out_only_after_silence():
    clock = Clock()
    p = Patience(10.0, clock=clock)
    clock.t += 9.0
    assert not p.exhausted()
    p.heard("preparing: the evaluation mask 40 %")      # a status renews it, however long start-up takes
    for _ in range(100):
        clock.t += 9.0
        assert not p.exhausted()
        p.heard()
    clock.t += 10.5
    assert p.exhausted()
    assert "silent for 10 s" in p.reason() and "evaluation mask 40 %" in p.reason()


def test_node_wait_counts_from_the_last_node_up():
    clock = Clock()
    w = NodeWait(31, 60.0, clock=clock)
    assert w.update(0) is False
    for up in range(1, 31):
        clock.t += 50.0                                   # 25 min in all: never cut short while nodes come
        assert not w.expired()
        assert w.update(up) is True
        assert w.update(up) is False
    assert w.detail() == "30 of 31 nodes up"
    clock.t += 61.0
    assert w.expired()


def test_reporter_sets_the_status_and_prints_now_and_then():
    clock = Clock()
    lines = []
    status = StartupStatus(lambda data: None)
    r = Reporter("the evaluation mask", status, print_fn=lambda s, **k: lines.append(s), every_s=5.0, clock=clock)
    for done in range(1, 11):
        clock.t += 1.0
        r(done, 10)
        assert status.current() == Starting("preparing", f"the evaluation mask {done * 10} %")
    assert lines == ["world: preparing the evaluation mask: 50 % (5 s)", "world: preparing the evaluation mask: 100 % (10 s)"]


def test_status_is_sent_periodically_until_stopped():
    sent = []
    status = StartupStatus(sent.append, period_s=0.02).start()
    status.set("waiting", "3 of 5 nodes up")
    time.sleep(0.2)
    status.stop()
    n = len(sent)
    assert n >= 3
    assert decode(sent[0], Starting).phase == "preparing"
    assert decode(sent[-1], Starting) == Starting("waiting", "3 of 5 nodes up")
    time.sleep(0.1)
    assert len(sent) == n


class FakeProc:
    def __init__(self, rc=None):
        self.rc = rc
        self.pid = 0

    def poll(self):
        return self.rc


def test_supervisor_does_not_restart_a_node_that_gave_up_and_stops_the_run():
    spawned, gave_up, lines = [], [], []
    procs = {"robot1": FakeProc(), "robot2": FakeProc()}

    def spawn(name, module, args):
        spawned.append(name)
        return procs[name]

    done = threading.Event()
    sup = Supervisor(spawn, print_fn=lines.append, poll_s=0.01, on_give_up=lambda n: (gave_up.append(n), done.set()))
    sup.start_node(1, "robot1", "agents", [], None)
    sup.start_node(2, "robot2", "agents", [], None)
    sup.watch()
    procs["robot2"].rc = EXIT_GAVE_UP
    assert done.wait(2.0)
    time.sleep(0.05)
    sup.stop_watching()
    assert gave_up == ["robot2"] and sup.gave_up == ["robot2"]
    assert spawned == ["robot1", "robot2"]                 # not restarted
    assert any("robot2 gave up waiting for the world" in s for s in lines)


def test_a_node_waits_while_the_world_says_it_is_starting_and_gives_up_on_silence(tmp_path):
    """Live, one world and one robot (< 60 s): the robot outlasts its 4 s patience while the world waits for
    central (its start-up status keeps it), then exits 75 once the world is frozen and says nothing."""
    import os
    import signal
    import subprocess
    import sys
    from pathlib import Path

    from relaymap.launcher import free_port

    root = Path(__file__).resolve().parents[1]
    port = free_port()
    env = dict(os.environ, RELAYMAP_CACHE=str(tmp_path / "cache"), PYTHONUNBUFFERED="1")
    world = subprocess.Popen([sys.executable, "-m", "world", "--scenario", "house", "--robots", "1", "--no-auth",
                              "--startup-timeout", "60", "--listen", f"tcp/127.0.0.1:{port}"],
                             cwd=root, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    robot = subprocess.Popen([sys.executable, "-m", "agents", "--id", "1", "--connect", f"tcp/127.0.0.1:{port}",
                              "--config-timeout", "4"], cwd=root, env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.PIPE, text=True)
    try:
        lines = []
        deadline = time.monotonic() + 45
        while time.monotonic() < deadline:
            line = world.stdout.readline()
            if not line:
                break
            lines.append(line)
            if "1 of 2 nodes up" in line:
                break
        assert "1 of 2 nodes up" in "".join(lines), "".join(lines)
        time.sleep(7.0)                          # longer than the robot's patience: the status renews it
        assert robot.poll() is None
        os.kill(world.pid, signal.SIGSTOP)       # the world goes silent
        assert robot.wait(timeout=30) == EXIT_GAVE_UP
        assert "gave up" in robot.stderr.read()
    finally:
        if world.poll() is None:
            os.kill(world.pid, signal.SIGCONT)
            world.terminate()
            world.wait(15)
        if robot.poll() is None:
            robot.kill()
            robot.wait(5)


def test_relaymap_run_hands_liveness_to_the_world(tmp_path, monkeypatch):
    import relaymap.launcher
    from relaymap.cli import main

    seen = {}

    class FakeLauncher:
        def __init__(self, world_args, robots, out, **kw):
            seen["args"] = world_args

        def run(self):
            return 0

    monkeypatch.setattr(relaymap.launcher, "Launcher", FakeLauncher)
    assert main(["run", "--scenario", "house", "--liveness", "90", "--out", str(tmp_path)]) == 0
    a = seen["args"]
    assert a[a.index("--liveness") + 1] == "90.0"
