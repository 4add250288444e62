"""The evaluator's bookkeeping: ground truth over the run, central's maps, node stats, result.json.

It sits in the world process because that is where ground truth is; no robot or central decision reads it.
"""
from __future__ import annotations

import logging
import math
from pathlib import Path

import numpy as np

from mapcore.grid import GridMeta
from mapcore.poses import relative
from protocol import keys
from protocol.codec import FrameError, inflate_map
from world import evaluate
from world.configs import max_map_side_m
from world.delivery import delivery
from world.fault_log import FaultLog
from world.trajectory_log import TrajectoryLog

log = logging.getLogger("world.recorder")


class Recorder:
    def __init__(self, scenario, world, seed: int, progress=None):
        """``progress(done, total)`` hears how the evaluation mask goes when it is not cached."""
        self.scenario = scenario
        self.max_map_side_m = max_map_side_m(scenario)
        self.world = world
        self.seed = seed
        self.complete = evaluate.complete_mask_cached(
            scenario.name, scenario.grid, scenario.meta, scenario.source, scenario.robot.radius,
            range_max=scenario.lidar.range_max, progress=progress)
        self.paths: dict[int, list[tuple[float, float]]] = {i: [r.pose[:2]] for i, r in world.robots.items()}
        self.completion_per_iteration: list[float] = []
        self.timeline: list[tuple[float, float]] = []  # (sim time, completion %) at every merged map
        self.iterations = 0
        self.iteration_started = 0
        self.last_map: tuple[np.ndarray, GridMeta] | None = None
        self.coverage = 0.0
        self.stats: dict[int, dict] = {}
        self.end_reason = None
        self.end_reach = {"within_reach_cells": None, "unobservable_cells": None}  # at central's end (End)
        self.choices: list[dict] = []
        # per robot, per lidar tick: true pose and odometry in the robot's own frame, and its estimate
        self.start = {i: r.pose for i, r in world.robots.items()}
        self.poses: dict[int, TrajectoryLog] = {i: TrajectoryLog() for i in world.robots}
        self.merge: dict[int, dict] = {}
        self.faults = FaultLog()
        self.operator = {"commands": [], "home_at_s": None, "paused_wall_s": 0.0}  # world/operator.py

    def on_sense(self, tick: int) -> None:
        """Before tick ``tick``'s inputs go out: what the robots' estimates will be compared with."""
        if tick % self.world.lidar_every == 0:
            for i, r in self.world.robots.items():
                self.poses[i].add(tick, relative(self.start[i], r.pose), r.odom)

    def on_placement(self, msg) -> None:
        """Central's transforms against the truth: each robot frame is its true start pose (world frame)."""
        for r, T in msg.transforms.items():
            if r not in self.start:
                continue
            s = self.start[r]
            err_m = math.hypot(T[0] - s[0], T[1] - s[1])
            err_deg = abs(math.degrees((T[2] - s[2] + math.pi) % (2 * math.pi) - math.pi))
            m = self.merge.setdefault(r, {"placed_at_s": round(msg.t, 2), "max_err_m": 0.0, "max_err_deg": 0.0})
            m["max_err_m"] = round(max(m["max_err_m"], err_m), 4)
            m["max_err_deg"] = round(max(m["max_err_deg"], err_deg), 3)
            m["final_err_m"], m["final_err_deg"] = round(err_m, 4), round(err_deg, 3)

    def on_estimate(self, msg) -> None:
        if msg.robot in self.poses:
            self.poses[msg.robot].set_estimate(msg.tick, msg.pose)

    def on_tick(self) -> None:
        if self.world.tick % 5 == 0:
            for i, r in self.world.robots.items():
                self.paths[i].append(r.pose[:2])

    def on_map(self, msg) -> None:
        try:
            grid = inflate_map(msg.cells, msg.rows, msg.cols, msg.resolution, self.max_map_side_m)
        except FrameError as e:  # central sent something broken, or a bomb
            self.world.rejects.reject(keys.EVAL_MAP, e.reason)
            return
        meta = GridMeta(msg.resolution, msg.origin[0], msg.origin[1])
        self.last_map = (grid, meta)
        self.coverage = evaluate.completion_pct(grid, meta, self.complete, self.scenario.meta)
        self.timeline.append((round(msg.t, 2), round(self.coverage, 2)))
        if not msg.final and msg.iteration >= 1:
            while len(self.completion_per_iteration) < msg.iteration:
                self.completion_per_iteration.append(round(self.coverage, 2))
            self.completion_per_iteration[msg.iteration - 1] = round(self.coverage, 2)
            self.iterations = max(self.iterations, msg.iteration)

    def on_iteration(self, msg) -> None:
        if msg.frontiers >= 0:  # the message that starts an iteration (its end says -1)
            self.iteration_started = max(self.iteration_started, msg.iteration)
        self.choices.append({"iteration": msg.iteration, "t": msg.t, "frontiers": msg.frontiers,
                             "choices": {str(k): v for k, v in sorted(msg.choices.items())}})

    def on_team_event(self, msg) -> None:
        self.faults.on_team_event(msg)

    def on_stats(self, msg) -> None:
        self.stats[msg.node] = {"rejected": msg.rejected, "max_hops": msg.max_hops, "delivered": msg.delivered,
                                **msg.extra}

    def result(self, wall_time_s: float) -> dict:
        counts = self.world.medium.counts
        max_hops = max([s.get("max_hops", 0) for s in self.stats.values()] + [0])
        rejected = {("central" if n == 0 else str(n)): sum(s["rejected"].values())
                    for n, s in sorted(self.stats.items())}
        rejected["world"] = self.world.rejects.total
        sim_t = self.world.t
        bytes_by_type = {k: 0 for k in ("map", "frontiers", "passdown", "completion", "beacon", "ack", "placement")}
        bytes_by_type.update(counts.get("bytes_by_type", {}))
        ate, ate_odom = {}, {}
        for i in sorted(self.world.robots):
            _, truth, est, odom = self.poses[i].matched()
            ate[str(i)] = evaluate.ate(est, truth)
            ate_odom[str(i)] = evaluate.ate(odom, truth)
        quality = ({"occupied_precision": None, "free_precision": None} if self.last_map is None else
                   evaluate.map_quality(self.last_map[0], self.last_map[1], self.scenario.grid, self.scenario.meta))
        return {
            "scenario": self.scenario.name,
            "robots": len(self.world.robots),
            "range_m": self.scenario.radio.range_m,
            "seed": self.seed,
            "iterations": self.iterations,
            "completion_pct": round(self.coverage, 2),
            "completion_per_iteration": self.completion_per_iteration,
            # sim time at which central's merged map first showed 50 / 90 / 95 % (None: never)
            "time_to_pct_s": {str(p): next((t for t, c in self.timeline if c >= p), None) for p in (50, 90, 95)},
            "sim_time_s": round(sim_t, 2),
            "wall_time_s": round(wall_time_s, 2),
            "real_time_factor": round(sim_t / wall_time_s, 2) if wall_time_s > 0 else None,
            "path_length_m": {str(i): round(r.path_m, 2) for i, r in sorted(self.world.robots.items())},
            "radio": {"sent": counts["sent"], "delivered": counts["delivered"],
                      "dropped_range": counts["dropped_range"], "dropped_random": counts.get("dropped_random", 0),
                      "relayed": counts["relayed"], "max_hops": max_hops,
                      **self.world.medium.report()},  # by cause; latency and capacity figures (world/radio.py)
            "map_max_hops": {k[len("map_max_hops_"):]: int(v) for k, v in sorted(self.stats.get(0, {}).items())
                             if k.startswith("map_max_hops_")},
            "bytes_by_type": bytes_by_type,
            "rejected_frames": rejected,
            "rejected_at_world": dict(sorted(self.world.rejects.by_key.items())),
            "faults": self.faults.to_dict(),
            "operator": self._operator(),
            "delivery": delivery(self.stats, self.world.robots),
            "ate": ate,
            "ate_odometry": ate_odom,
            "map_quality": quality,
            "merge": {"mode": self.scenario.merge,
                      **{str(r): self.merge.get(r, {"placed_at_s": None}) for r in sorted(self.world.robots)}},
            "end_reason": self.end_reason,
            # what was still within the team's reach when central ended the run (docs/algorithms.md, "No
            # early end"): unknown cells a chain-reachable place sees, and cells found unobservable
            "end_reach": self.end_reach,
            "policy": self.scenario.hierarchy.policy,
            "iteration_log": self.choices,
            # the scenario as run, command-line overrides included (noise, radio, teammate fixes, caps)
            "settings": self.scenario.to_dict(),
        }

    def _operator(self) -> dict:
        """The operator's record (world/operator.py); once the team was sent home, how far each robot truly
        ended from its start pose."""
        rec = dict(self.operator)
        if rec.get("home_at_s") is not None:
            rec["distance_from_start_m"] = {
                str(i): round(math.hypot(r.pose[0] - self.start[i][0], r.pose[1] - self.start[i][1]), 3)
                for i, r in sorted(self.world.robots.items())}
        return rec

    def write(self, out_dir: Path, wall_time_s: float, links) -> dict:
        out_dir.mkdir(parents=True, exist_ok=True)
        res = self.result(wall_time_s)
        evaluate.write_result(out_dir / "result.json", res)
        evaluate.write_trajectories(out_dir / "trajectories.csv.gz", self.world.dt,
                                    {i: log.matched() for i, log in self.poses.items()})
        if self.last_map is not None:
            grid, meta = self.last_map
        else:
            grid, meta = np.full((1, 1), -1, np.int8), self.scenario.meta
        final_poses = {i: r.pose for i, r in self.world.robots.items()}
        evaluate.render_final(out_dir / "final.png", grid, meta, self.scenario.grid, self.scenario.meta,
                              self.paths, self.scenario.source, final_poses, links)
        return res
