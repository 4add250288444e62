"""The simulated world: physics, odometry, lidar and the radio medium, stepped by the lockstep loop.

Pure: no Zenoh. Ground truth (true poses, the map) lives only here and in the evaluator.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from protocol.codec import RejectLog
from protocol.messages import Frame
from world import geometry
from world.lidar import Lidar
from world.odometry import Odometry
from world.physics import Physics
from world.radio import Transmission, medium_for
from world.scenario import TICK_S

CENTRAL = 0


@dataclass
class RobotTruth:
    pose: tuple
    odom: tuple
    path_m: float = 0.0


class World:
    """One scenario's ground truth and the models that turn it into sensor readings and radio links."""

    def __init__(self, scenario, seed: int, dt: float = TICK_S):
        self.scenario = scenario
        self.dt = dt
        self.seed = seed
        rects = geometry.walls_from_grid(scenario.grid, scenario.meta, scenario.unknown_is_solid)
        # solid/free cell faces, solid on the left: same hits as the boxes, fewer segments, one-sided tests
        self.segments = geometry.boundary_segments(scenario.grid, scenario.meta, scenario.unknown_is_solid)
        rs = scenario.robot
        self.physics = Physics(rects, robot_radius=rs.radius, max_v=rs.max_v, max_w=rs.max_w)
        ls = scenario.lidar
        self.lidar = Lidar(self.segments, n_beams=ls.beams, range_min=ls.range_min, range_max=ls.range_max,
                           sigma=ls.sigma, one_sided=True)
        self.lidar_every = max(1, int(round(1.0 / (ls.rate_hz * dt))))
        self.robots: dict[int, RobotTruth] = {}
        self.odometry: dict[int, Odometry] = {}
        self.lidar_rng: dict[int, np.random.Generator] = {}
        for i, pose in enumerate(scenario.start_poses, start=1):
            self.physics.add_robot(i, pose)
            p = self.physics.pose(i)
            self.robots[i] = RobotTruth(p, (0.0, 0.0, 0.0))
            self.odometry[i] = Odometry(scenario.odometry, seed=seed * 1000 + i)
            # one generator per robot: readings do not depend on the order robots are processed in
            self.lidar_rng[i] = np.random.default_rng([seed, i, 7])
        r = scenario.radio
        self.medium = medium_for(r, self.segments, seed, dt)
        self.source = tuple(scenario.source)
        self.rejects = RejectLog("world")
        self.tick = 0

    @property
    def t(self) -> float:
        return round(self.tick * self.dt, 6)

    def positions(self, live: set[int] | None = None) -> dict[int, tuple[float, float]]:
        """Radio positions: central at the source, robots at their true poses (only live nodes)."""
        pos = {CENTRAL: self.source}
        for i, r in self.robots.items():
            pos[i] = (r.pose[0], r.pose[1])
        if live is not None:
            pos = {k: v for k, v in pos.items() if k in live}
        return pos

    def sense(self, rid: int) -> tuple[tuple, np.ndarray | None]:
        """The robot's odometry pose and, on lidar ticks, a scan that sees walls and the other robots."""
        r = self.robots[rid]
        scan = None
        if self.tick % self.lidar_every == 0:
            others = [(o.pose[0], o.pose[1], self.scenario.robot.radius)
                      for j, o in self.robots.items() if j != rid]
            scan = self.lidar.scan(r.pose, others, self.lidar_rng[rid]).astype(np.float32)
        return r.odom, scan

    def step(self, cmds: dict[int, tuple[float, float]]) -> None:
        """Apply velocity commands for one tick and advance physics and odometry."""
        for rid in self.robots:
            v, w = cmds.get(rid, (0.0, 0.0))
            self.physics.set_cmd(rid, v, w)
        self.physics.step(self.dt)
        for rid, r in self.robots.items():
            new = self.physics.pose(rid)
            r.path_m += math.hypot(new[0] - r.pose[0], new[1] - r.pose[1])
            r.odom = self.odometry[rid].update(r.pose, new)
            r.pose = new
        self.tick += 1

    def parse_tx(self, node: int, raws: list[bytes]) -> list[Transmission]:
        """Read the link header of each frame a node transmitted; foreign or malformed frames are rejected."""
        out = []
        key = f"radio/tx/{node}"
        for raw in raws:
            f = self.rejects.decode(key, raw, Frame)
            if f is None:
                continue
            if f.src != node:
                self.rejects.reject(key, "frame src does not match its transmit key")
                continue
            out.append(Transmission(src=node, dst=f.dst, data=raw, kind=f.ptype, origin=f.origin))
        return out

    def deliver(self, tx_by_node: dict[int, list[Transmission]], live: set[int]) -> dict[int, list[bytes]]:
        """Deliver one tick's transmissions, in (sender id, batch order) order."""
        ordered = [t for node in sorted(tx_by_node) for t in tx_by_node[node]]
        return self.medium.deliver(ordered, self.positions(live))
