"""End to end: real processes, real Zenoh sessions, real radio frames through the world.

A corridor longer than the radio range forces relaying: the far robot's map must reach central through the
other robot. While it runs, a process without credentials is refused, and one with robot 1's puts junk on
every key: the world counts what lands on robot 1's own keys, and the router lets nothing else through.
"""
import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from protocol import keys
from mapcore.grid import GridMeta
from mapcore.mapio import save_map

ROOT = Path(__file__).resolve().parents[1]


def corridor_scenario(tmp: Path) -> Path:
    """A 10 m x 2.4 m corridor with a side room; the source at the west end. Two robots at 3 m reach all of it
    only through a relay, and the chain reaches every part, so a run needs no excursions and ends soon."""
    res = 0.05
    W, H = int(11.0 / res), int(5.0 / res)
    g = np.full((H, W), 100, np.int8)
    meta = GridMeta(res, 0.0, 0.0)

    def free(x0, y0, x1, y1):
        g[int(y0 / res):int(y1 / res), int(x0 / res):int(x1 / res)] = 0

    free(0.5, 1.0, 10.5, 3.4)  # corridor
    free(5.0, 3.5, 7.0, 4.6)  # room north
    free(5.6, 3.3, 6.5, 3.6)  # its door
    save_map(tmp / "corridor_map.yaml", g, meta)
    sc = {
        "name": "corridor",
        "map": "corridor_map.yaml",
        "source": [1.2, 2.2],
        "robots": {"count": 2, "placement": "near_source", "spacing_m": 0.6},
        "radio": {"range_m": 3.0},
        "limits": {"max_iterations": 40, "max_sim_time_s": 900},
    }
    path = tmp / "corridor.yaml"
    path.write_text(yaml.safe_dump(sc))
    return path


BURST_ROUNDS = 20
JUNK = [b"\xc1\xc1\xc1", b"", b"\x93\x01\x02\x03", bytes(range(64)),
        __import__("msgpack").packb({"_v": 1, "_t": "tick", "tick": "x", "t": 0})]


def inject_garbage(out: Path, port: int, stop: threading.Event, counts: dict):
    """What a process on this machine can do during the run: without credentials, nothing (the router
    refuses it); with robot 1's (a compromised robot), put junk on robot 1's own keys, which the world
    reads and must count, and try every other key, which the router must refuse."""
    import zenoh

    from protocol.access import read_credentials
    from protocol.session import open_client

    cred = out / "credentials" / "robot1.cred"
    while not cred.exists() and not stop.wait(0.1):
        pass
    s = open_client(f"tcp/127.0.0.1:{port}", timeout_s=60, credentials=read_credentials(cred))
    try:  # the router is up: a session without credentials must not open
        open_client(f"tcp/127.0.0.1:{port}", timeout_s=2).close()
        counts["unauthenticated"] = "connected"
    except ConnectionError:
        counts["unauthenticated"] = "refused"
    own = [keys.radio_tx(1), keys.cmd(1), keys.eval_estimate(1), keys.eval_stats(1)]
    others = [keys.CLOCK, keys.CONTROL_SHUTDOWN, keys.CONTROL_END, keys.EVAL_MAP, keys.EVAL_ITERATION,
              keys.eval_stats(0), keys.radio_rx(0), keys.radio_rx(1), keys.radio_rx(2), keys.radio_tx(0),
              keys.radio_tx(2), keys.sensors(1), keys.sensors(2), keys.cmd(2)]
    ticks = []
    clock = s.declare_subscriber(keys.CLOCK, lambda sample: ticks.append(1))  # robot 1 may read the clock
    try:
        # a burst once the lockstep runs (the world reads by then), well before the run ends
        while len(ticks) < 50 and not stop.wait(0.1):
            pass
        for _ in range(BURST_ROUNDS):
            for k in own + others:
                for j in JUNK:
                    s.put(k, j, congestion_control=zenoh.CongestionControl.BLOCK)
                    counts["own" if k in own else "others"] = counts.get("own" if k in own else "others", 0) + 1
    finally:
        clock.undeclare()
        s.close()


@pytest.fixture(scope="module")
def corridor_run(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("corridor")
    scenario = corridor_scenario(tmp)
    out = tmp / "out"
    from relaymap.launcher import free_port
    port = free_port()
    stop = threading.Event()
    counts = {}
    th = threading.Thread(target=inject_garbage, args=(out, port, stop, counts), daemon=True)
    th.start()
    t0 = time.monotonic()
    proc = subprocess.run(
        [sys.executable, "-m", "relaymap.cli", "run", "--scenario", str(scenario), "--robots", "2", "--range", "3",
         "--seed", "3", "--out", str(out), "--port", str(port)],
        cwd=ROOT, capture_output=True, text=True, timeout=1200)
    stop.set()
    th.join(60)
    result = json.loads((out / "result.json").read_text()) if (out / "result.json").exists() else None
    return proc, result, out, counts, time.monotonic() - t0


def test_run_ends_with_a_result(corridor_run):
    proc, result, out, _, wall = corridor_run
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert result is not None
    assert result["iterations"] >= 1
    assert result["completion_pct"] > 30.0
    assert (out / "map.yaml").exists() and (out / "map.pgm").exists() and (out / "final.png").exists()
    assert (out / "trajectories.csv.gz").exists()
    assert "results" in proc.stdout


def test_far_robot_map_was_relayed(corridor_run):
    _, result, _, _, _ = corridor_run
    assert result["radio"]["max_hops"] >= 2
    assert result["radio"]["relayed"] > 0
    assert max(result["map_max_hops"].values()) >= 2, result["map_max_hops"]


def test_out_of_range_frames_were_dropped(corridor_run):
    _, result, _, _, _ = corridor_run
    assert result["radio"]["dropped_range"] > 0
    assert result["radio"]["delivered"] > 0


def test_garbage_is_counted_and_crashes_nothing(corridor_run):
    proc, result, out, counts, _ = corridor_run
    assert counts["unauthenticated"] == "refused"
    assert counts.get("own", 0) > 0 and counts.get("others", 0) > 0
    rej = result["rejected_frames"]
    # every junk message on robot 1's own keys reached the world and was counted there, each once; nothing
    # on the keys robot 1 may not put on reached anyone
    assert rej["world"] == counts["own"], (rej, counts)
    for node in ("central", "1", "2"):
        assert rej.get(node, 0) == 0, rej
    for name in ("world", "central", "robot1", "robot2"):
        log = (out / "logs" / f"{name}.log").read_text()
        assert "Traceback" not in log, f"{name} crashed:\n{log[-2000:]}"
