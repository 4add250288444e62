"""End to end through the real processes: a run over a radio with every impairment at once.

The corridor of test_integration (2 robots, 3 m, its far robot relayed) with path loss instead of the
disk, 100 ms +/- 50 ms per hop, bursts (20 % of the time bad, 1 s, 80 % loss), 10 % i.i.d. loss and
16 kbit/s per node behind a 2000-byte queue, set from the command line with --set. Each impairment's
counter must move, and the run must still end by itself with a map that the relays brought in.
"""
import json
import subprocess
import sys
from pathlib import Path

from relaymap.launcher import free_port
from test_integration import corridor_scenario

ROOT = Path(__file__).resolve().parents[1]
IMPAIRED = ["radio.model=pathloss", "radio.latency_s=0.1", "radio.jitter_s=0.05", "radio.burst.bad_fraction=0.2",
            "radio.drop_prob=0.1", "radio.bandwidth_bps=16000", "radio.queue_bytes=2000"]


def test_an_impaired_run_counts_every_cause_and_still_maps(tmp_path):
    scenario = corridor_scenario(tmp_path)
    out = tmp_path / "out"
    sets = [a for s in IMPAIRED for a in ("--set", s)]
    proc = subprocess.run(
        [sys.executable, "-m", "relaymap.cli", "run", "--scenario", str(scenario), "--robots", "2", "--range", "3",
         "--seed", "3", "--max-sim-time", "150", "--out", str(out), "--port", str(free_port()), *sets],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    r = json.loads((out / "result.json").read_text())
    radio = r["radio"]
    assert r["settings"]["radio"]["model"] == "pathloss" and r["settings"]["radio"]["bandwidth_bps"] == 16000
    for cause in ("dropped_signal", "dropped_burst", "dropped_random", "dropped_capacity", "delayed",
                  "capacity_waited"):
        assert radio[cause] > 0, (cause, radio)
    assert radio["dropped_range"] == 0  # with path loss, a frame too far is a signal drop
    assert radio["mean_delay_s"] > 0.1 and radio["capacity_dropped_bytes"] > 0
    # the run goes on: maps reach central over two hops, and the exploration ends by itself
    assert radio["delivered"] > 0 and radio["relayed"] > 0 and max(r["map_max_hops"].values()) >= 2
    assert r["iterations"] >= 1 and r["completion_pct"] > 30.0
    assert r["outcome"]["ok"], r["outcome"]
    assert "radio impairments: dropped" in proc.stdout
