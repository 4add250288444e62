"""The attacks that once worked against a run, replayed against the real processes with the credentials
an attacker would plausibly hold (none, or one robot's: a compromised robot 2). None may change the run:
iterations, completion, map quality, radio counts and ATE equal a clean run's. docs/security.md."""
from __future__ import annotations

import json
import subprocess
import sys
import threading
import zlib
from pathlib import Path

import pytest
import zenoh

from protocol import keys
from protocol.codec import deflate_cells, encode
from protocol.messages import (KIND_DATA, Cmd, End, EvalMap, EvalStats, Frame, MapUpdate, RxBatch, Tick,
                               TxBatch)
from relaymap.launcher import free_port
from test_integration import corridor_scenario

ROOT = Path(__file__).resolve().parents[1]
SAME = ("iterations", "completion_pct", "completion_per_iteration", "map_quality", "radio", "ate", "sim_time_s",
        "end_reason")


def _forged_map() -> bytes:
    """Robot 2's map as a forger would make it: version 1e9, every cell occupied."""
    import numpy as np
    grid = np.full((200, 200), 100, np.int8)
    return encode(MapUpdate(2, 10 ** 9, 1.0, 200, 200, 0.05, (-5.0, -5.0), deflate_cells(grid)))


def attack(out: Path, port: int, stop: threading.Event, log: dict) -> None:
    from protocol.access import read_credentials
    from protocol.session import open_client

    cred = out / "credentials" / "robot2.cred"
    while not cred.exists() and not stop.wait(0.1):
        pass
    s = open_client(f"tcp/127.0.0.1:{port}", timeout_s=60, credentials=read_credentials(cred))
    try:
        try:
            open_client(f"tcp/127.0.0.1:{port}", timeout_s=2).close()
            log["no credentials"] = "connected"
        except ConnectionError:
            log["no credentials"] = "refused"
        ticks: list[int] = []
        clock = s.declare_subscriber(keys.CLOCK, lambda sample: ticks.append(1))
        while len(ticks) < 30 and not stop.wait(0.05):
            pass
        put = lambda key, data: s.put(key, data, congestion_control=zenoh.CongestionControl.BLOCK)  # noqa: E731
        forged = Frame(2, 0, KIND_DATA, 2, 0, 999, 16, 1, "map", _forged_map())
        bomb = zlib.compress(bytes(64 << 20), 9)  # 64 MiB of zeros, declared 16384 x 16384
        for _ in range(3):
            put(keys.cmd(3), encode(Cmd(2 ** 62, 0.26, 1.0)))        # take over robot 3's motors
            put(keys.cmd(2), encode(Cmd(2 ** 62, 0.26, 1.0)))        # freeze its own robot for good
            put(keys.radio_rx(0), encode(RxBatch(2 ** 40, [encode(forged)])))  # around the radio medium
            put(keys.CLOCK, encode(Tick(2 ** 40, 1.0)))
            put(keys.radio_tx(2), encode(TxBatch(2 ** 40, [encode(forged)])))  # through it, for a future tick
            put(keys.CONTROL_END, encode(End("forged", 40, 1.0)))   # end the run
            put(keys.EVAL_MAP, encode(EvalMap(40, 1.0, 16384, 16384, 0.05, (0.0, 0.0), bomb, True)))
            put(keys.eval_stats(0), encode(EvalStats(0, {}, 0, 0, {})))
        tokens = [s.liveliness().declare_token(keys.alive(n)) for n in (3, 0)]  # take a node's slot
        stop.wait(2.0)
        for t in tokens:
            t.undeclare()
        clock.undeclare()
        log["done"] = True
    finally:
        s.close()


def _run(tmp: Path, attacked: bool) -> tuple[subprocess.CompletedProcess, dict, dict]:
    scenario = corridor_scenario(tmp)
    out, port, stop, log = tmp / "out", free_port(), threading.Event(), {}
    th = threading.Thread(target=attack, args=(out, port, stop, log), daemon=True)
    if attacked:
        th.start()
    proc = subprocess.run(
        [sys.executable, "-m", "relaymap.cli", "run", "--scenario", str(scenario), "--robots", "2", "--range", "3",
         "--seed", "3", "--out", str(out), "--port", str(port)], cwd=ROOT, capture_output=True, text=True,
        timeout=900)
    stop.set()
    if attacked:
        th.join(60)
    return proc, json.loads((out / "result.json").read_text()), log


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    return _run(tmp_path_factory.mktemp("clean"), False), _run(tmp_path_factory.mktemp("attacked"), True)


def test_every_attack_leaves_the_run_as_a_clean_run(runs):
    (clean_proc, clean, _), (proc, attacked, log) = runs
    assert clean_proc.returncode == 0 and proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert log == {"no credentials": "refused", "done": True}
    for key in SAME:
        assert attacked[key] == clean[key], key
    assert attacked["outcome"] == {"ok": True, "problems": []}


def test_what_reached_the_world_was_refused_and_counted(runs):
    (_, clean, _), (_, attacked, _) = runs
    assert clean["rejected_frames"]["world"] == 0
    # robot 2's own keys: three far-future commands and three far-future batches; nothing else got through
    assert attacked["rejected_frames"]["world"] == 6
    for node in ("central", "1", "2"):
        assert attacked["rejected_frames"].get(node, 0) == 0
