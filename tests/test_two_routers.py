"""Across hosts, on one machine: the integration tests' corridor (2 robots at 3 m, seed 3) once with the
world's router alone and once with a second router (python -m protocol.router) on another loopback
port, robot 1 on the world's router and robot 2 on the second (relaymap run --routers 2). Every frame still
goes through the world's radio medium and the run is in lockstep sim time, so the two results are the same
run: iterations, completion, the radio's counts and the hops of each map."""
import json
import re
import subprocess
import sys
import time

import pytest

from test_integration import ROOT, corridor_scenario

SAME = ("iterations", "completion_pct", "completion_per_iteration", "radio", "map_max_hops", "end_reason",
        "sim_time_s", "time_to_pct_s", "bytes_by_type", "rejected_frames", "delivery", "map_quality")
WALL_CLOCK = ("wall_time_s", "real_time_factor")


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("routers")
    scenario = corridor_scenario(tmp)
    out = {}
    for routers in (1, 2):
        folder = tmp / f"routers{routers}"
        t0 = time.monotonic()
        proc = subprocess.run(
            [sys.executable, "-m", "relaymap.cli", "run", "--scenario", str(scenario), "--robots", "2", "--range",
             "3", "--seed", "3", "--out", str(folder), "--routers", str(routers)],
            cwd=ROOT, capture_output=True, text=True, timeout=1200)
        result = json.loads((folder / "result.json").read_text()) if (folder / "result.json").exists() else None
        out[routers] = (proc, result, folder, time.monotonic() - t0)
    return out


def test_both_runs_end_with_a_valid_result(runs):
    for routers, (proc, result, _, _) in runs.items():
        assert proc.returncode == 0, (routers, proc.stdout[-3000:] + proc.stderr[-3000:])
        assert result is not None and result["outcome"]["ok"], routers


def test_robot2_went_through_the_second_router_and_robot1_through_the_world_s(runs):
    proc, _, folder, _ = runs[2]
    router_log = (folder / "logs" / "router-host2.log").read_text()
    host_ep = re.search(r"robots 2 connect on (tcp/127\.0\.0\.1:\d+); linked to the world's router at "
                        r"(tcp/127\.0\.0\.1:\d+)", router_log)
    assert host_ep, router_log
    assert f"joined the router at {host_ep.group(1)}" in (folder / "logs" / "robot2.log").read_text()
    assert f"joined the router at {host_ep.group(2)}" in (folder / "logs" / "robot1.log").read_text()
    assert host_ep.group(1) != host_ep.group(2)


def test_the_two_router_run_equals_the_one_router_run(runs):
    (_, one, _, _), (_, two, _, _) = runs[1], runs[2]
    for key in SAME:
        assert two[key] == one[key], (key, one[key], two[key])
    assert two["radio"]["relayed"] > 0 and max(two["map_max_hops"].values()) >= 2  # robot 2's map was relayed


def test_nothing_but_the_wall_clock_differs(runs):
    (_, one, _, _), (_, two, _, _) = runs[1], runs[2]
    differ = sorted(k for k in set(one) | set(two) if one.get(k) != two.get(k) and k not in WALL_CLOCK)
    assert differ == [], {k: (one.get(k), two.get(k)) for k in differ}


def test_the_three_host_layout_over_mutual_tls_gives_the_same_result(runs, tmp_path):
    """docs/deployment.md's three-host layout, by hand, on loopback: the world (and its router) and central,
    host router hostb carrying robot 1 and host router hostc carrying robot 2, every link mutual TLS."""
    from relaymap.launcher import free_port

    scenario = corridor_scenario(tmp_path)
    cli = [sys.executable, "-m", "relaymap.cli"]
    subprocess.run([*cli, "certificates", "--robots", "2", "--out", str(tmp_path / "tls"), "--router", "hostb",
                    "--router", "hostc"], check=True, cwd=ROOT, capture_output=True)
    subprocess.run([*cli, "credentials", "--robots", "2", "--out", str(tmp_path / "creds"), "--router", "hostb=1",
                    "--router", "hostc=2"], check=True, cwd=ROOT, capture_output=True)
    tls, creds, out = str(tmp_path / "tls"), tmp_path / "creds", tmp_path / "out"
    world_ep, b_ep, c_ep = (f"tls/localhost:{free_port()}" for _ in range(3))
    logs = open(tmp_path / "nodes.log", "w")

    def start(*args):
        return subprocess.Popen([sys.executable, "-m", *args], cwd=ROOT, stdout=logs, stderr=logs)

    world = subprocess.Popen([sys.executable, "-m", "world", "--scenario", str(scenario), "--robots", "2", "--range",
                              "3", "--seed", "3", "--listen", world_ep, "--out", str(out), "--tls", tls,
                              "--users", str(creds / "users.txt"), "--credentials", str(creds / "world.cred"),
                              "--router", "hostb=1", "--router", "hostc=2"],
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    routers = [start("protocol.router", "--name", name, "--robots", ids, "--connect", world_ep, "--listen", ep,
                     "--tls", tls, "--users", str(creds / f"users-{name}.txt"), "--credentials",
                     str(creds / f"router-{name}.cred")) for name, ids, ep in (("hostb", "1", b_ep), ("hostc", "2", c_ep))]
    nodes = [start("central", "--connect", world_ep, "--out", str(out), "--tls", tls, "--credentials",
                   str(creds / "central.cred"))]
    nodes += [start("agents", "--id", str(i), "--connect", ep, "--tls", tls, "--credentials",
                    str(creds / f"robot{i}.cred")) for i, ep in ((1, b_ep), (2, c_ep))]
    try:
        text, _ = world.communicate(timeout=900)
        assert world.returncode == 0, text
        for n in nodes:
            assert n.wait(timeout=30) == 0
        for r in routers:
            assert r.poll() is None  # a host router runs until it is stopped
    finally:
        for p in (world, *nodes, *routers):
            if p.poll() is None:
                p.terminate()
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
        logs.close()
    three = json.loads((out / "result.json").read_text())
    one = runs[1][1]
    for key in SAME:
        assert three[key] == one[key], (key, one[key], three[key])
    joined = (tmp_path / "nodes.log").read_text()
    assert f"node 1 joined the router at {b_ep}" in joined and f"node 2 joined the router at {c_ep}" in joined
