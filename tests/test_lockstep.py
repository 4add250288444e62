"""The world's lockstep engine (world/lockstep.py) on its own, and one run both ways: through the real
processes over Zenoh and in one process (relaymap/inprocess.py) must give the same result."""
from __future__ import annotations

import argparse
import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from protocol import keys
from protocol.codec import decode, encode
from protocol.messages import Cmd, End, Frame, RxBatch, Sensors, Tick, TxBatch
from test_integration import corridor_scenario
from world.lockstep import Lockstep
from world.recorder import Recorder
from world.scenario import load_scenario
from world.sim import World

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def house():
    return load_scenario("house", robots=2)


def started(scenario) -> Lockstep:
    """An engine whose central and two robots are up and in the lockstep, before tick 0's inputs."""
    world = World(scenario, seed=1)
    engine = Lockstep(world, Recorder(scenario, world, 1))
    for n in (0, 1, 2):
        engine.handle("alive", keys.alive(n), True)
    assert engine.all_up()
    engine.start()
    return engine


def answer(engine: Lockstep, nodes, v: float = 0.0, tick: int | None = None) -> None:
    """Each of ``nodes`` answers the current tick (or ``tick``): robots a Cmd, every node an empty TxBatch."""
    k = engine.world.tick if tick is None else tick
    for n in nodes:
        if n != 0:
            engine.receive(keys.cmd(n), encode(Cmd(k, v, 0.0)))
        engine.receive(keys.radio_tx(n), encode(TxBatch(k, [])))


def test_a_tick_s_inputs_are_every_live_robot_s_sensors_every_live_node_s_radio_then_the_clock(house):
    engine = started(house)
    out = engine.inputs()
    assert [k for k, _ in out] == [keys.sensors(1), keys.sensors(2), keys.radio_rx(0), keys.radio_rx(1),
                                   keys.radio_rx(2), keys.CLOCK]
    assert decode(out[-1][1], Tick).tick == 0
    assert decode(out[0][1], Sensors).scan is not None  # tick 0 is a lidar tick
    assert decode(out[2][1], RxBatch).frames == []


def test_a_node_that_never_answers_is_waited_for_until_it_is_dropped(house):
    engine = started(house)
    engine.inputs()
    answer(engine, (0, 1))
    assert engine.waiting() == {2}
    engine.receive(keys.radio_tx(2), encode(TxBatch(0, [])))
    assert engine.waiting() == {2}  # a robot owes its Cmd too
    engine.drop(2)
    assert engine.waiting() == set()
    engine.advance()
    assert keys.sensors(2) not in dict(engine.inputs())  # out of the lockstep and the radio
    # its liveliness token coming back puts it back in
    engine.handle("alive", keys.alive(2), True)
    assert 2 in engine.live and 2 in engine.waiting()


def test_frames_of_tick_k_are_the_radio_input_of_tick_k_plus_1(house):
    engine = started(house)
    engine.inputs()
    beacon = encode(Frame(0, -1, "beacon", 0, -1, 1, 1, 1, "beacon", b""))
    engine.receive(keys.radio_tx(0), encode(TxBatch(0, [beacon])))
    answer(engine, (1, 2))
    engine.advance()
    inputs = dict(engine.inputs())
    assert decode(inputs[keys.radio_rx(1)], RxBatch).frames == [beacon]
    assert decode(inputs[keys.radio_rx(0)], RxBatch).frames == []  # a sender does not hear itself


def test_a_cmd_older_than_the_last_one_is_ignored(house):
    engine = started(house)
    engine.inputs()
    answer(engine, (0, 1, 2), v=0.2)
    engine.receive(keys.cmd(1), encode(Cmd(-1, 0.9, 0.0)))  # arrives late, from an older tick
    assert engine.cmds[1] == (0.2, 0.0)
    engine.advance()
    assert engine.world.robots[1].path_m > 0.0


def test_only_replies_to_the_current_tick_count_once_each(house):
    """The attacks of a far-future Cmd (taking over a robot's motors) and of a batch for another tick: both
    rejected and counted; the first reply to the tick is the one that counts."""
    engine = started(house)
    engine.inputs()
    rej = engine.world.rejects.by_reason
    assert engine.handle("cmd", keys.cmd(1), Cmd(2 ** 62, 0.9, 0.0)) is None
    assert engine.handle("tx", keys.radio_tx(1), TxBatch(5, [])) is None
    assert rej["command for another tick"] == 1 and rej["transmit batch for another tick"] == 1
    assert engine.handle("cmd", keys.cmd(1), Cmd(0, 0.2, 0.0)) == 1  # robot 1's own reply
    assert engine.handle("cmd", keys.cmd(1), Cmd(0, 0.9, 0.0)) is None
    assert engine.handle("tx", keys.radio_tx(1), TxBatch(0, [])) == 1
    assert engine.handle("tx", keys.radio_tx(1), TxBatch(0, [])) is None
    assert rej["second command for a tick"] == 1 and rej["second transmit batch for a tick"] == 1
    assert engine.cmds[1] == (0.2, 0.0)
    answer(engine, (0, 2))
    engine.advance()
    engine.inputs()
    answer(engine, (0, 1, 2), v=0.1)  # tick 1 is taken as usual: nothing of the future Cmd is left
    assert engine.cmds[1] == (0.1, 0.0)


def test_real_time_pacing_takes_late_replies(house):
    world = World(house, seed=1)
    engine = Lockstep(world, Recorder(house, world, 1), accept_late=True)
    for n in (0, 1, 2):
        engine.handle("alive", keys.alive(n), True)
    engine.start()
    engine.inputs()
    engine.advance()  # nobody answered tick 0 in time
    assert engine.handle("tx", keys.radio_tx(1), TxBatch(0, [])) == 1  # its frames go out with tick 1's
    assert engine.handle("cmd", keys.cmd(1), Cmd(3, 0.1, 0.0)) is None  # a future tick still is not


def test_central_s_end_ends_the_run_after_its_tick(house):
    engine = started(house)
    engine.inputs()
    engine.receive(keys.CONTROL_END, encode(End("no frontiers left", 3, 0.0)))
    engine.receive(keys.CONTROL_END, encode(End("a second end", 4, 0.0)))  # the first one stands
    answer(engine, (0, 1, 2))
    assert engine.over is None
    engine.advance()
    assert engine.over == "central ended the run: no frontiers left"
    assert engine.rec.end_reason == "no frontiers left" and engine.world.tick == 1


def test_the_sim_time_cap_and_a_vanished_central_end_the_run(house):
    capped = started(dataclasses.replace(house, limits=dataclasses.replace(house.limits, max_sim_time_s=0.2)))
    for _ in range(2):
        assert capped.over is None
        capped.inputs()
        answer(capped, (0, 1, 2))
        capped.advance()
    assert capped.over == capped.rec.end_reason == "sim time cap 0 s"
    graced = dataclasses.replace(house, limits=dataclasses.replace(house.limits, central_grace_s=0.5))
    engine = started(graced)
    engine.inputs()
    engine.handle("alive", keys.alive(0), False)
    assert engine.waiting() == {1, 2}
    ticks = 0
    while engine.over is None:  # the robots go on without central for its grace, then the run ends
        answer(engine, (1, 2))
        engine.advance()
        engine.inputs()
        ticks += 1
    assert ticks == 6 and engine.world.t == pytest.approx(0.6)
    assert engine.over == "central has been gone for 0.5 s; ending the run"
    assert engine.rec.end_reason == "central is gone"
    assert engine.rec.faults.to_dict()["outages"][0]["node"] == "central"


def test_central_due_back_from_a_fault_does_not_end_the_run(house):
    engine = started(dataclasses.replace(house, limits=dataclasses.replace(house.limits, central_grace_s=0.2)))
    engine.inputs()
    engine.fault_down(0, "kill:central@0s+10s")
    engine.held_out = {0}
    for _ in range(10):
        answer(engine, (1, 2))
        engine.advance()
        engine.inputs()
    assert engine.over is None
    assert engine.rec.faults.to_dict()["outages"][0]["how"] == "fault kill:central@0s+10s"


def test_what_the_world_does_not_accept_is_counted_as_rejected(house):
    engine = started(house)
    rejects = engine.world.rejects
    engine.receive(keys.radio_tx(7), encode(TxBatch(0, [])))  # not a node of this run
    engine.receive(keys.cmd(0), encode(Cmd(0, 1.0, 0.0)))  # central has no motors
    engine.receive(keys.radio_tx(1), b"\xc1\xc1")  # not msgpack
    forged = encode(Frame(2, -1, "beacon", 2, -1, 1, 1, 1, "beacon", b""))
    engine.receive(keys.radio_tx(1), encode(TxBatch(0, [forged])))  # src is not the sender
    engine.receive(keys.sensors(1), b"anything")  # another node's input: not the world's business
    assert rejects.total == 4
    assert engine.tx[0][1] == []


def _process_run(scenario: Path, out: Path, cap_s: float) -> dict:
    from relaymap.launcher import free_port

    proc = subprocess.run(
        [sys.executable, "-m", "relaymap.cli", "run", "--scenario", str(scenario), "--robots", "2", "--range", "3",
         "--max-sim-time", str(cap_s), "--out", str(out), "--port", str(free_port())],
        cwd=ROOT, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return json.loads((out / "result.json").read_text())


def test_a_run_in_process_gives_the_result_of_the_same_run_over_zenoh(tmp_path):
    """Iterations, completion, radio counts, ATE, map quality, the iteration log and central's final map:
    everything but the wall time is the same whichever way the messages travelled."""
    from mapcore.mapio import load_map
    from relaymap.inprocess import run_in_process
    from world.configs import with_overrides

    cap_s = 40.0
    scenario = corridor_scenario(tmp_path)
    by_zenoh = _process_run(scenario, tmp_path / "zenoh", cap_s)
    args = argparse.Namespace(max_sim_time=cap_s, max_iterations=None, teammate_fixes=None, merge=None)
    sc = with_overrides(load_scenario(str(scenario), robots=2, range_m=3.0, seed=1), args)
    in_process = run_in_process(sc, 1, out_dir=tmp_path / "inprocess")
    assert in_process["iterations"] >= 2 and in_process["radio"]["relayed"] > 0  # a run with something in it
    # the world's result; the launcher may add its own judgement of the run to result.json
    figures = set(in_process) - {"wall_time_s", "real_time_factor"}
    assert {k: in_process[k] for k in figures} == {k: by_zenoh.get(k) for k in figures}
    (g1, m1), (g2, m2) = (load_map(tmp_path / d / "map.yaml") for d in ("zenoh", "inprocess"))
    assert m1 == m2 and np.array_equal(g1, g2)


def test_a_node_s_tick_decodes_and_encodes_what_goes_over_the_wire():
    """protocol.node's tick functions, which node processes and the in-process runner share: radio frames
    that do not decode are counted, not handed on; an oversized outgoing frame is dropped; the radio batch
    comes last, after the command."""
    from protocol.codec import RejectLog
    from protocol.messages import MAX_FRAME_BYTES
    from protocol.node import TickOutput, tick_input, tick_replies

    rejects = RejectLog("robot 1")
    beacon = Frame(0, -1, "beacon", 0, -1, 1, 1, 1, "beacon", b"")
    scan = np.arange(4, dtype=np.float32)
    inp = tick_input(1, rejects, Tick(3, 0.3), RxBatch(3, [encode(beacon), b"junk"]),
                     Sensors(3, 0.3, (1.0, 2.0, 0.0), scan.tobytes()))
    assert inp.frames == [beacon] and rejects.total == 1
    assert inp.odom == (1.0, 2.0, 0.0) and np.array_equal(inp.scan, scan)
    big = Frame(1, -1, "data", 1, 0, 2, 8, 1, "map", bytes(MAX_FRAME_BYTES))
    small = Frame(1, -1, "beacon", 1, -1, 3, 1, 1, "beacon", b"")
    out = TickOutput(frames=[big, small], cmd=(0.1, 0.2), publish=[(keys.eval_estimate(1), b"x")])
    replies = tick_replies(1, 3, out, robot=True)
    assert [k for k, _ in replies] == [keys.eval_estimate(1), keys.cmd(1), keys.radio_tx(1)]
    assert decode(replies[1][1], Cmd) == Cmd(3, 0.1, 0.2)
    assert decode(replies[2][1], TxBatch) == TxBatch(3, [encode(small)])


def test_a_working_note_for_this_tick_resets_the_liveness_timer_but_is_no_reply(house):
    """Central's plan on a large map may take longer than the world's liveness: its "working" notes for
    the current tick keep it from being dropped, and its tick is still waited for."""
    from protocol.messages import Working
    engine = started(house)
    engine.inputs()
    answer(engine, (1, 2))
    engine.receive(keys.working(0), encode(Working(0)))  # decodes as the world's subscriber would
    assert engine.handle("working", keys.working(0), Working(0)) == 0
    assert engine.handle("working", keys.working(0), Working(7)) is None  # another tick: nothing
    assert engine.handle("working", keys.working(9), Working(0)) is None  # no such node
    assert engine.waiting() == {0}


def test_a_node_says_it_is_working_while_a_step_runs_long(monkeypatch):
    """protocol/node.py: while one tick's step runs, a note every WORKING_EVERY_S; none between steps."""
    import threading
    import time

    from protocol import node as node_mod
    from protocol.messages import Working

    class Session:
        def __init__(self):
            self.puts = []

        def put(self, key, data, **kw):
            self.puts.append((key, decode(data, Working)))

    class Handler:
        rejects = None

    monkeypatch.setattr(node_mod, "WORKING_EVERY_S", 0.05)
    s = Session()
    n = node_mod.LockstepNode(s, 0, Handler(), robot=False)
    stop = threading.Event()
    t = threading.Thread(target=n._say_working, args=(stop,), daemon=True)
    t.start()
    time.sleep(0.2)
    assert s.puts == []  # no step running
    n._busy_since, n._busy_tick = time.monotonic(), 12
    time.sleep(0.4)
    n._busy_tick = None
    said = len(s.puts)
    time.sleep(0.2)
    stop.set()
    t.join(1.0)
    assert said >= 3 and len(s.puts) == said
    assert all(k == keys.working(0) and w.tick == 12 for k, w in s.puts)
