"""One exploration in one process: the world, central and the robots without Zenoh, for debugging and benches.

The world is the same lockstep engine the Zenoh world runs (world/lockstep.py), and each node goes
through the same tick functions as a node process (protocol/node.py): every tick the engine's encoded
outputs are decoded by each node as its subscriptions would, and what the node sends (its command, its
radio batch, its eval publications) goes back into the engine as the world would receive it. At the
end, central's final output and every node's stats take the path of the world's shutdown. So a run
here gives the figures ``relaymap run`` gives for the same scenario and seed; only the wall time differs.
"""
from __future__ import annotations

import time
from pathlib import Path

from agents.robot import Robot
from central.station import Station
from protocol import keys
from protocol.codec import decode, encode
from protocol.messages import MissionConfig, RobotConfig, RxBatch, Sensors, Tick
from protocol.node import final_output, stats_message, tick_input, tick_replies
from world.configs import mission_config, robot_config
from world.lockstep import Lockstep
from world.recorder import Recorder
from world.sim import CENTRAL, World


class InProcessRun:
    """A scenario's World, Station and Robots, stepped one tick at a time through the lockstep engine."""

    def __init__(self, scenario, seed: int = 1, out_dir: Path | None = None):
        self.out_dir = out_dir
        self.world = World(scenario, seed)
        self.recorder = Recorder(scenario, self.world, seed)
        self.engine = Lockstep(self.world, self.recorder)
        # configurations as the nodes fetch them from the world: encoded, then decoded
        mission = decode(encode(mission_config(scenario, self.world)), MissionConfig)
        self.station = Station(mission, out_dir)
        self.robots = {i: Robot(decode(encode(robot_config(scenario, self.world, i)), RobotConfig))
                       for i in self.world.robots}
        self.nodes = {CENTRAL: self.station, **self.robots}
        for n in self.nodes:
            self.engine.handle("alive", keys.alive(n), True)
        self.engine.start()

    def step(self) -> bool:
        """One tick: its inputs to every node, their replies to the engine, the world advanced. Returns
        whether the run goes on."""
        inputs = dict(self.engine.inputs())
        for n, handler in self.nodes.items():
            robot = n != CENTRAL
            rejects = handler.rejects
            tick = rejects.decode(keys.CLOCK, inputs[keys.CLOCK], Tick)
            rx = rejects.decode(keys.radio_rx(n), inputs[keys.radio_rx(n)], RxBatch)
            sensors = rejects.decode(keys.sensors(n), inputs[keys.sensors(n)], Sensors) if robot else None
            out = handler.step(tick_input(n, rejects, tick, rx, sensors))
            for key, data in tick_replies(n, tick.tick, out, robot):
                self.engine.receive(key, data)
        self.engine.advance()  # its only other output, the true poses, has no listener here
        return self.engine.over is None

    def finish(self, wall_s: float) -> dict:
        """The world's shutdown: every node's final output and stats to the evaluator, then the result
        (written to ``out_dir`` if there is one)."""
        for n, handler in self.nodes.items():
            for key, data in final_output(handler):
                self.engine.receive(key, data)
            self.engine.receive(*stats_message(n, handler))
        return self.engine.result(self.out_dir, wall_s)

    def run(self, until_s: float | None = None) -> dict:
        """Step to the end of the run (or until sim time ``until_s``), then finish; the result dict."""
        t0 = time.monotonic()
        while self.step() and (until_s is None or self.world.t < until_s):
            pass
        return self.finish(time.monotonic() - t0)


def run_in_process(scenario, seed: int = 1, until_s: float | None = None, out_dir: Path | None = None) -> dict:
    """Run ``scenario`` in one process and return the evaluation, as result.json of ``relaymap run``."""
    return InProcessRun(scenario, seed, out_dir).run(until_s)
