"""Bad command-line values and scenario files stop with a message that names the field."""
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]


def run(*args, module="relaymap.cli"):
    return subprocess.run([sys.executable, "-m", module, *args], cwd=ROOT, capture_output=True, text=True,
                          timeout=60)


@pytest.mark.parametrize("args,field", [
    (["run", "--robots", "0"], "--robots"),
    (["run", "--range", "abc"], "--range"),
    (["run", "--seed", "-1"], "--seed"),
    (["run", "--source", "1"], "--source"),
    (["run", "--teammate-fixes", "maybe"], "--teammate-fixes"),
])
def test_bad_flags_name_the_flag(args, field):
    p = run(*args)
    assert p.returncode == 2
    assert field in p.stderr


def test_bad_scenario_file_names_the_field(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"name": "x", "map": str(ROOT / "scenarios" / "house_map.yaml"),
                                   "source": [-3.0, 1.0], "radio": {"range_m": "far"}}))
    p = run("run", "--scenario", str(bad), "--out", str(tmp_path / "out"))
    assert p.returncode == 2
    assert "radio.range_m" in p.stderr


def test_unknown_scenario_name_is_an_error():
    p = run("run", "--scenario", "no-such-place")
    assert p.returncode == 2 and "no-such-place" in p.stderr


@pytest.mark.parametrize("module,flag", [("world", "--listen"), ("central", "--connect"), ("agents", "--connect")])
def test_each_process_explains_its_flags(module, flag):
    p = run("--help", module=module)
    assert p.returncode == 0 and flag in p.stdout


def test_bad_endpoint_names_the_flag():
    p = run("--id", "1", "--connect", "localhost", module="agents")
    assert p.returncode == 2 and "--connect" in p.stderr
