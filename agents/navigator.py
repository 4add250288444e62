"""A goal's life: plan with A*, follow, replan as the map grows, and give up after a sim-time timeout.

Keeps planner (agents.planner) and controller (agents.controller) apart, as Nav2 does; this module only
sequences them. A stuck or unreachable goal ends as "failed", so an iteration never hangs; the bounds
(deadline, failed plans, forced replans) are in agents/deadlines.py.
"""
from __future__ import annotations

import math

from agents import deadlines
from agents.controller import PathFollower
from agents.planner import plan


class Navigator:
    def __init__(self, cfg):
        self.cfg = cfg
        self.follower = PathFollower(max_v=cfg.max_v, max_w=cfg.max_w, robot_radius=cfg.radius)
        self.scan = None
        self.clear()

    def clear(self) -> None:
        self.goal = None
        self.path = None
        self.next_plan = 0.0
        self.deadline = 0.0
        self.plan_failures = 0
        self.blocked = 0
        self.failure = ""  # why the last drive failed, for the log: a user asks first why a goal failed

    def set_goal(self, goal_xy, t: float) -> None:
        self.clear()
        self.goal = (float(goal_xy[0]), float(goal_xy[1]))
        self.next_plan = t
        self.deadline = None

    def _fail(self, why: str):
        self.failure = why
        return 0.0, 0.0, "failed"

    def on_scan(self, scan) -> None:
        self.scan = scan

    def step(self, pose, grid, t: float):
        """One control step: (v, w, status) with status idle | planning | following | arrived | failed."""
        if self.goal is None:
            return 0.0, 0.0, "idle"
        if self.deadline is None:
            d = math.hypot(self.goal[0] - pose[0], self.goal[1] - pose[1])
            self.deadline = deadlines.drive_deadline(t, d, self.cfg)
        if t > self.deadline:
            return self._fail(f"drive deadline ({self.deadline:.0f} s) passed")
        if self.path is None or t >= self.next_plan:
            path = plan(grid.to_grid(), grid.meta, (pose[0], pose[1]), self.goal, self.cfg.radius)
            self.next_plan = t + deadlines.REPLAN_S
            if path is None:
                self.plan_failures += 1
                self.path = None
                if self.plan_failures >= deadlines.MAX_PLAN_FAILURES:
                    return self._fail(f"no path on its map {self.plan_failures} times in a row")
                self.next_plan = t + deadlines.PLAN_RETRY_S
                return 0.0, 0.0, "planning"
            self.plan_failures = 0
            self.path = path
            self.follower.set_path(path)
        if self.scan is None:
            return 0.0, 0.0, "planning"
        v, w, status = self.follower.compute(pose, self.scan, 2 * math.pi / len(self.scan))
        if status == "arrived":
            return 0.0, 0.0, "arrived"
        if status == "blocked":
            self.blocked += 1
            if self.blocked >= deadlines.MAX_BLOCKED:
                return self._fail(f"blocked {self.blocked} times by what its map does not show")
            self.next_plan = t  # replan around whatever blocks us
        return v, w, "following"
