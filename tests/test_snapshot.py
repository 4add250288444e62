"""A node's saved state (protocol/snapshot.py) is the node: restored, it goes on exactly as the original."""
import os
import stat

import pytest

from agents.robot import Robot
from central.station import Station
from protocol import snapshot
from relaymap.inprocess import InProcessRun
from test_integration import corridor_scenario
from world.scenario import load_scenario


def _swap_in_restored(run: InProcessRun, folder) -> None:
    """Save every node of ``run`` to ``folder`` and carry on with what is loaded back."""
    for n, handler in list(run.nodes.items()):
        path = folder / f"node{n}.pkl"
        snapshot.save(path, handler)
        assert stat.S_IMODE(os.stat(path).st_mode) == 0o600
        restored = snapshot.load(path, Station if n == 0 else Robot, n)
        assert restored is not handler
        run.nodes[n] = restored
    run.station = run.nodes[0]
    run.robots = {n: h for n, h in run.nodes.items() if n != 0}


def test_nodes_restored_mid_run_give_the_same_run(tmp_path):
    scenario = load_scenario(str(corridor_scenario(tmp_path)), robots=2, range_m=3.0, seed=1)
    reference, restored = InProcessRun(scenario, 1), InProcessRun(scenario, 1)
    for run in (reference, restored):
        while run.world.t < 25.0 and run.step():
            pass
    _swap_in_restored(restored, tmp_path)
    a, b = reference.run(until_s=50.0), restored.run(until_s=50.0)
    for r in (a, b):
        r.pop("wall_time_s"), r.pop("real_time_factor")
    assert a == b
    assert a["iterations"] >= 1


def test_a_saved_robot_is_small_and_keeps_its_map(tmp_path):
    scenario = load_scenario(str(corridor_scenario(tmp_path)), robots=2, range_m=3.0, seed=1)
    run = InProcessRun(scenario, 1)
    while run.world.t < 20.0 and run.step():
        pass
    robot = run.robots[1]
    path = tmp_path / "robot1.pkl"
    snapshot.save(path, robot)
    assert path.stat().st_size < 2_000_000  # the 1280 x 1280 grids are saved as their observed window
    back = snapshot.load(path, Robot, 1)
    assert (back.grid.logodds == robot.grid.logodds).all()
    assert back.map_version == robot.map_version and back.pose == robot.pose


def test_a_state_file_that_is_not_the_node_s_is_refused(tmp_path):
    scenario = load_scenario(str(corridor_scenario(tmp_path)), robots=2, range_m=3.0, seed=1)
    run = InProcessRun(scenario, 1)
    snapshot.save(tmp_path / "robot1.pkl", run.robots[1])
    with pytest.raises(snapshot.SnapshotError, match="not the saved state of node 2"):
        snapshot.load(tmp_path / "robot1.pkl", Robot, 2)
    with pytest.raises(snapshot.SnapshotError, match="not the saved state of node 0"):
        snapshot.load(tmp_path / "robot1.pkl", Station, 0)
    (tmp_path / "torn.pkl").write_bytes(b"\x80\x05garbage")
    with pytest.raises(snapshot.SnapshotError, match="cannot read"):
        snapshot.load(tmp_path / "torn.pkl", Robot, 1)
    with pytest.raises(snapshot.SnapshotError, match="no saved state"):
        snapshot.load(tmp_path / "missing.pkl", Robot, 1)


def test_every_map_central_acknowledges_is_in_its_saved_state_first(tmp_path):
    """What a central crashing right after any tick would restore holds every map version it had
    acknowledged by then: it is saved after the tick's step, before the tick's acknowledgements leave."""
    from protocol.codec import decode
    from protocol.messages import Ack, MapUpdate

    scenario = load_scenario(str(corridor_scenario(tmp_path)), robots=2, range_m=3.0, seed=1)
    run = InProcessRun(scenario, 1)
    station, original = run.station, run.station.step
    saved: dict[int, int] = {}
    checked = []

    def step(inp):
        out = original(inp)
        if station.snapshot_due():  # what the node shell saves now, before the replies go out
            saved.update({r: v for r, (_, _, v) in station.maps.items()})
        for f in out.frames:
            if f.ptype != "ack":
                continue
            pending = run.robots[f.target].router._outbox.get(decode(f.payload, Ack).seq) if f.target in run.robots else None
            if pending is not None and pending.ptype == "map":
                version = decode(pending.payload, MapUpdate).version
                assert saved.get(f.target, 0) >= version
                checked.append(version)
        return out

    station.step = step
    run.run(until_s=40.0)
    assert len(checked) >= 10  # maps were acknowledged, each one checked
