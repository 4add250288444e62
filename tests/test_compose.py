"""docker-compose.yml as a user runs it: the image builds from the base image given by RELAYMAP_BASE, the
README's command (`up --build --exit-code-from world world`) runs a small scenario to the end, every
container exits 0, and the results land on the host, owned by the uid the containers ran as, with the
same figures as `relaymap run` of that scenario and seed. Skipped, with the reason, where no Docker engine
runs (on this kind of machine ../shared/tools/docker-setup.sh installs and starts one)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import uuid
from pathlib import Path

import pytest
import yaml

from relaymap.launcher import free_port
from test_integration import corridor_scenario

ROOT = Path(__file__).resolve().parents[1]
LOCAL_BASE = "local/python:3.11-slim"  # the stand-in docker-setup.sh builds where Docker Hub is out of reach
# What may differ from `relaymap run`: wall-clock time, and the scenario's path (runs/... in the container).
WALL_CLOCK = {"wall_time_s", "real_time_factor"}


def _run(cmd, **kw):
    return subprocess.run(cmd, capture_output=True, text=True, **kw)


@pytest.fixture(scope="module")
def docker_engine():
    if shutil.which("docker") is None:
        pytest.skip("no Docker engine: the docker command is not installed (bash ../shared/tools/docker-setup.sh)")
    info = _run(["docker", "info", "--format", "{{.ServerVersion}}"], timeout=60)
    if info.returncode != 0:
        pytest.skip(f"no Docker engine runs: docker info failed: {(info.stderr or info.stdout).strip()[-300:]}")


def _frontend(name: str) -> list[str]:
    cmd = ["docker", "compose"] if name == "v2" else ["docker-compose"]
    if shutil.which(cmd[0]) is None or _run([*cmd, "version"], timeout=60).returncode != 0:
        pytest.skip(f"compose {name} ({' '.join(cmd)}) is not installed")
    return cmd


def _base_image() -> str:
    """RELAYMAP_BASE if set; else the local stand-in where it exists; else compose's default."""
    if os.environ.get("RELAYMAP_BASE"):
        return os.environ["RELAYMAP_BASE"]
    if _run(["docker", "image", "inspect", LOCAL_BASE], timeout=60).returncode == 0:
        return LOCAL_BASE
    return "python:3.11-slim"


def _small_scenario(runs: Path) -> Path:
    """The integration tests' corridor, with the compose file's three robots and a 3-iteration cap."""
    path = corridor_scenario(runs)
    sc = yaml.safe_load(path.read_text())
    sc["robots"]["count"] = 3
    sc["limits"]["max_iterations"] = 3
    path.write_text(yaml.safe_dump(sc))
    return path


def _faults(result: dict) -> dict:
    """result.json's faults; reports of one sim time are listed as they reached the world, in no set order."""
    f = result["faults"]
    return {**f, "reports": sorted(f["reports"], key=lambda r: sorted(r.items()))}


@pytest.fixture(scope="module")
def native_result(tmp_path_factory):
    """`relaymap run` of the same scenario and seed, for the figures the compose run must repeat."""
    tmp = tmp_path_factory.mktemp("native")
    scenario = _small_scenario(tmp)
    proc = _run([sys.executable, "-m", "relaymap.cli", "run", "--scenario", str(scenario), "--robots", "3",
                 "--range", "3", "--seed", "3", "--out", str(tmp / "out")], cwd=ROOT, timeout=600)
    assert (tmp / "out" / "result.json").exists(), proc.stdout[-2000:] + proc.stderr[-2000:]
    return json.loads((tmp / "out" / "result.json").read_text())


@pytest.mark.timeout(1800)  # a first build installs every dependency; later builds reuse that layer
@pytest.mark.parametrize("frontend", ["v2", "v1"])
def test_compose_up_runs_a_scenario_to_the_end_as_the_caller(docker_engine, frontend, tmp_path, native_result):
    compose = _frontend(frontend)
    # As root, a uid that is not root's, to see that the containers run as the one given.
    uid, gid = (4242, 4242) if os.getuid() == 0 else (os.getuid(), os.getgid())
    runs = tmp_path / "runs"
    runs.mkdir()
    _small_scenario(runs)
    if os.getuid() == 0:
        for p in [runs, *runs.iterdir()]:
            os.chown(p, uid, gid)
    project = f"relaymaptest{uuid.uuid4().hex[:8]}"
    env = {**os.environ, "RELAYMAP_BASE": _base_image(), "RELAYMAP_UID": str(uid), "RELAYMAP_GID": str(gid),
           "RELAYMAP_RUNS": str(runs), "RELAYMAP_PORT": str(free_port()),
           "RELAYMAP_SCENARIO": "runs/corridor.yaml", "RELAYMAP_RANGE": "3", "RELAYMAP_SEED": "3"}
    base = [*compose, "-p", project, "-f", str(ROOT / "docker-compose.yml")]
    try:
        up = _run([*base, "up", "--build", "--exit-code-from", "world", "world"], cwd=ROOT, env=env, timeout=1500)
        states = _run(["docker", "ps", "-a", "--filter", f"label=com.docker.compose.project={project}",
                       "--format", "{{.Label \"com.docker.compose.service\"}} {{.Status}}"], timeout=60).stdout
        logs = _run([*base, "logs", "--no-color"], cwd=ROOT, env=env, timeout=120).stdout
    finally:
        _run([*base, "down", "--remove-orphans"], cwd=ROOT, env=env, timeout=300)
    report = f"{up.stdout[-3000:]}\n{up.stderr[-3000:]}\n{states}\n{logs[-4000:]}"
    assert up.returncode == 0, report
    assert "world: done after 3 iterations" in up.stdout, report
    exited = dict(line.split(" ", 1) for line in states.strip().splitlines())
    assert sorted(exited) == ["central", "credentials", "robot1", "robot2", "robot3", "world"], report
    assert all(s.startswith("Exited (0)") for s in exited.values()), report

    out = runs / "compose"
    made = [out / name for name in ("result.json", "final.png", "map.yaml", "map.pgm")]
    creds = sorted((out / "credentials").iterdir())
    assert [p.name for p in creds] == ["central.cred", "operator.cred", "robot1.cred", "robot2.cred", "robot3.cred",
                                       "users.txt", "world.cred"]
    for p in [out, *made, *creds]:
        assert (p.stat().st_uid, p.stat().st_gid) == (uid, gid), p
    assert all(p.stat().st_mode & 0o077 == 0 for p in creds)

    result = json.loads((out / "result.json").read_text())
    assert (result["robots"], result["range_m"], result["seed"]) == (3, 3.0, 3)
    same = set(result) - WALL_CLOCK - {"settings", "faults"}
    assert {k: result[k] for k in same} == {k: native_result.get(k) for k in same}
    assert _faults(result) == _faults(native_result)
    settings = {k: v for k, v in result["settings"].items() if k not in ("file", "map")}
    assert settings == {k: v for k, v in native_result["settings"].items() if k not in ("file", "map")}
