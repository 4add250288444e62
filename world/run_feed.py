"""The world's feed of a run to the recording and the live view (recording/): the truth it holds, what
central and the robots report to the evaluator, and what goes over the air.

The world is the evaluator: it has the true poses, the scans it generates, central's merged maps
(eval/map), each robot's pose estimate (eval/estimate/K) and the iteration log. A robot's own map, the
frontier lists, the pass-down lists, completions and beacons travel as radio frames; the feed reads them
off the air as a sniffer would, each distinct frame once, decoded with the codec's own bounds. A frame
that does not decode is simply not recorded. Nothing here feeds back into the run: the feed reads the
world and the messages, draws no random numbers and changes no state but its own.
"""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

from mapcore.poses import compose
from protocol.codec import FrameError, decode, inflate_map
from protocol.messages import KIND_BEACON, BeaconInfo, BeaconVector, Completion, Frame, FrontierList, MapUpdate, PassDown
from world.configs import max_map_side_m
from world.sim import CENTRAL

LINKS_EVERY_TICKS = 10  # radio links, goals and paths at 1 Hz: they change at walking pace
SEEN_MAX = 100_000  # distinct frames remembered for de-duplication (relayed and retransmitted copies)


def commit() -> str:
    """The source's git commit, or "unknown" outside a checkout."""
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).resolve().parent, capture_output=True,
                             text=True, timeout=5)
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 and out.stdout.strip() else "unknown"


def metadata(scenario, seed: int) -> dict[str, str]:
    """The recording's "relaymap" metadata record: what run it is, and the building's extent for the video."""
    sc = scenario.to_dict()
    h, w = scenario.grid.shape
    res = scenario.meta.resolution
    return {"scenario": scenario.name, "seed": str(seed), "robots": str(scenario.n_robots),
            "range_m": str(scenario.radio.range_m), "radio": json.dumps(sc["radio"], sort_keys=True),
            "source": json.dumps(list(scenario.source)), "start_poses": json.dumps(sc["start_poses"]),
            "bounds": json.dumps([scenario.meta.origin_x, scenario.meta.origin_y,
                                  scenario.meta.origin_x + w * res, scenario.meta.origin_y + h * res]),
            "lidar_rate_hz": str(scenario.lidar.rate_hz), "commit": commit()}


class RunFeed:
    def __init__(self, world, topics):
        self.world = world
        self.topics = topics
        self.start = {i: r.pose for i, r in world.robots.items()}  # each robot frame in the world frame
        self.max_map_side_m = max_map_side_m(world.scenario)
        ls = world.scenario.lidar
        self.lidar = (ls.range_min, ls.range_max, 1.0 / ls.rate_hz)
        self._seen: dict[tuple, None] = {}
        self.map_version: dict[int, int] = {}
        self.frontier_key: tuple = (-1, -1)
        self.chain_iteration = -1
        self.chains: dict[int, list[tuple]] = {}
        self.goals: dict[int, tuple] = {}
        self.paths: dict[int, list[tuple]] = {}
        self.undecoded = 0  # frames on the air the feed could not read (not an error for the run)

    # ---------------------------------------------------------------- the world's own truth

    def on_scan(self, robot: int, scan) -> None:
        """A scan the world has just generated for ``robot`` (its inputs of the current tick)."""
        self.topics.scan(self.world.t, robot, scan, *self.lidar)

    def on_tick(self, live: set[int]) -> None:
        """The current tick's inputs are out: true poses and /tf on lidar ticks, links and goals at 1 Hz."""
        w = self.world
        if w.tick % w.lidar_every == 0:
            self.topics.true_poses(w.t, {i: r.pose for i, r in w.robots.items()})
        if w.tick % LINKS_EVERY_TICKS == 0:
            pos = w.positions(live)
            self.topics.links(w.t, [(pos[a], pos[b]) for a, b in w.medium.links(pos)])
            self.topics.goals(w.t, self.goals, self.paths)

    # ---------------------------------------------------------------- what the evaluator is told

    def on_estimate(self, msg) -> None:
        if msg.robot in self.start:
            self.topics.estimate(round(msg.tick * self.world.dt, 6), msg.robot, compose(self.start[msg.robot], msg.pose))

    def on_merged_map(self, msg) -> None:
        try:
            grid = inflate_map(msg.cells, msg.rows, msg.cols, msg.resolution, self.max_map_side_m)
        except FrameError:
            return  # the evaluator counts it (world/recorder.py)
        self.topics.merged_map(msg.t, grid, msg.resolution, msg.origin)

    def on_iteration(self, msg) -> None:
        self.topics.iteration(msg.t, {"iteration": msg.iteration, "t": msg.t, "frontiers": msg.frontiers,
                                      "choices": {str(k): v for k, v in sorted(msg.choices.items())}})

    # ---------------------------------------------------------------- what goes over the air

    def on_air(self, transmissions: dict[int, list]) -> None:
        """The frames the nodes put on the air this tick (world/radio.py Transmission), each distinct one once."""
        for node in sorted(transmissions):
            for tx in transmissions[node]:
                try:
                    f = decode(tx.data, Frame)
                except FrameError:
                    self.undecoded += 1
                    continue
                key = (f.kind, f.origin, f.seq)
                if key in self._seen:
                    continue
                self._seen[key] = None
                if len(self._seen) > SEEN_MAX:
                    del self._seen[next(iter(self._seen))]
                try:
                    self._payload(f)
                except FrameError:
                    self.undecoded += 1

    def _payload(self, f) -> None:
        t = self.world.t
        if f.kind == KIND_BEACON:
            if f.origin in self.start and f.payload:
                info_bytes = decode(f.payload, BeaconVector).info  # the sender's own, path included
                if not info_bytes:
                    return
                info = decode(info_bytes, BeaconInfo)
                self.paths[f.origin] = [(info.x, info.y)] + list(zip(info.path[0::2], info.path[1::2]))
        elif f.ptype == "map":
            msg = decode(f.payload, MapUpdate)
            if msg.robot != f.origin or msg.robot not in self.start or msg.version <= self.map_version.get(msg.robot, -1):
                return
            grid = inflate_map(msg.cells, msg.rows, msg.cols, msg.resolution, self.max_map_side_m)
            self.map_version[msg.robot] = msg.version
            origin = compose(self.start[msg.robot], (msg.origin[0], msg.origin[1], 0.0))
            self.topics.robot_map(t, msg.robot, grid, msg.resolution, origin)
        elif f.ptype == "frontiers" and f.origin == CENTRAL:
            msg = decode(f.payload, FrontierList)
            if (msg.iteration, msg.revision) > self.frontier_key:
                self.frontier_key = (msg.iteration, msg.revision)
                self.topics.frontiers(t, [(p[0], p[1], p[2]) for p in msg.points if len(p) >= 3])
        elif f.ptype == "passdown":
            msg = decode(f.payload, PassDown)
            if msg.iteration < self.chain_iteration or f.target not in self.start:
                return
            if msg.iteration > self.chain_iteration:
                self.chain_iteration, self.chains = msg.iteration, {}
            self.chains[f.target] = [tuple(p) for p in msg.poses]
            self.topics.relay_chains(t, self.chains)
        elif f.ptype == "completion":
            msg = decode(f.payload, Completion)
            if msg.robot == f.origin and msg.robot in self.start:
                self.goals[msg.robot] = tuple(msg.goal)
                self.topics.goals(t, self.goals, self.paths)

    def close(self) -> None:
        self.topics.close()
