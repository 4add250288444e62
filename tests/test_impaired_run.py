"""A real run over an impaired radio: every impairment at once, and nothing a live robot sent is lost."""
import json
import subprocess
import sys
from pathlib import Path

from relaymap.launcher import free_port
from relaymap.outcome import NORMAL_ENDS
from test_integration import corridor_scenario

ROOT = Path(__file__).resolve().parents[1]
IMPAIRED = ["radio.drop_prob=0.2", "radio.burst.bad_fraction=0.2", "radio.burst.mean_bad_s=1",
            "radio.burst.loss_bad=0.8", "radio.latency_s=0.1", "radio.jitter_s=0.05", "radio.bandwidth_bps=250000"]


def test_a_run_over_a_lossy_slow_narrow_radio_completes_and_loses_nothing(tmp_path):
    scenario = corridor_scenario(tmp_path)
    sets = [a for item in IMPAIRED for a in ("--set", item)]
    p = subprocess.run([sys.executable, "-m", "relaymap.cli", "run", "--scenario", str(scenario), "--robots", "2",
                        "--range", "3", "--seed", "1", "--out", str(tmp_path / "out"), "--port", str(free_port()),
                        *sets], cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert p.returncode == 0, p.stdout + p.stderr
    r = json.loads((tmp_path / "out" / "result.json").read_text())
    radio = r["radio"]
    assert radio["dropped_random"] > 0 and radio["dropped_burst"] > 0 and radio["delayed"] > 0
    assert radio["mean_delay_s"] > 0.1  # more than the lockstep's own one tick
    assert r["iterations"] >= 2 and r["completion_pct"] > 50.0
    assert r["end_reason"] in NORMAL_ENDS
    for robot in ("1", "2"):
        for kind, row in r["delivery"][robot].items():
            assert row["lost"] == 0, (robot, kind, row)
        assert r["delivery"][robot]["maps"]["delivered"] > 0
