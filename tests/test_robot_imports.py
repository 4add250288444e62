"""What a robot process imports (issue 21, memory): only what it calls. Each library left out is RSS saved
in every one of the team's processes (scipy.ndimage alone: 24 MiB; docs/architecture.md)."""
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_a_robot_process_leaves_out_scipy_matplotlib_and_the_other_processes_code():
    code = "import json, sys, agents.__main__; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, check=True)
    mods = json.loads(out.stdout)
    for banned in ("scipy", "matplotlib", "mcap", "pymunk", "world", "central", "recording", "relaymap"):
        assert not [m for m in mods if m == banned or m.startswith(banned + ".")], banned
    assert "agents.robot" in mods and "zenoh" in mods  # the check ran on the real thing
