"""In-process harness for debugging: the same World, Station and Robot objects stepped without Zenoh.

Not the product (the product is separate processes over Zenoh); this runs the identical pure logic in one
process so that a failing scenario can be inspected and stepped.
"""
from __future__ import annotations

import numpy as np

from agents.robot import Robot
from central.station import Station
from protocol.codec import decode, encode
from protocol.messages import Frame, MissionConfig, RobotConfig
from protocol.node import TickInput
from world.sim import World


class InProcess:
    def __init__(self, scenario, seed=1):
        self.world = World(scenario, seed)
        sc = scenario
        from world.__main__ import mission_config
        self.mission = mission_config(sc, self.world)
        self.station = Station(self.mission)
        self.robots = {i: Robot(RobotConfig(i, sc.robot.radius, sc.robot.max_v, sc.robot.max_w, sc.lidar.beams,
                                            sc.lidar.range_max, self.world.dt)) for i in self.world.robots}
        self.rx = {}
        self.published = []

    def step(self):
        w = self.world
        k, t = w.tick, w.t
        tx, cmds = {}, {}
        live = {0, *self.robots}
        inp = TickInput(k, t, [decode(f, Frame) for f in self.rx.get(0, [])])
        out = self.station.step(inp)
        self.published += out.publish
        tx[0] = w.parse_tx(0, [encode(f) for f in out.frames])
        for rid, robot in self.robots.items():
            odom, scan = w.sense(rid)
            inp = TickInput(k, t, [decode(f, Frame) for f in self.rx.get(rid, [])], odom, scan)
            out = robot.step(inp)
            cmds[rid] = out.cmd or (0.0, 0.0)
            tx[rid] = w.parse_tx(rid, [encode(f) for f in out.frames])
        self.rx = w.deliver(tx, live)
        w.step(cmds)

    def run(self, until_s=None):
        limit = until_s or self.mission.max_sim_time_s
        while self.world.t < limit and self.station.ended is None:
            self.step()
        return self
