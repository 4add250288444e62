"""Local control: pure-pursuit path following with reactive lidar avoidance.

This is the local-planner half of move_base in the thesis set-up: it tracks the global A* path and
reacts to obstacles the global map does not hold yet (other robots, freshly seen walls). When it stays
blocked it says so, and the robot node replans.
"""
from __future__ import annotations

import math

import numpy as np

from mapcore.poses import wrap_angle

__all__ = ["PathFollower", "wrap_angle"]

FOLLOWING = "following"
ARRIVED = "arrived"
BLOCKED = "blocked"



class PathFollower:
    """Follows a waypoint path with pure pursuit and stops for obstacles in front.

    ``compute`` returns ``(v, w, status)``: status is "arrived" once the robot is within
    ``goal_tolerance`` of the last waypoint (or has no path), "blocked" once the forward sector has
    been obstructed on ``blocked_after`` calls without forward motion in between, else "following". The state (progress
    along the path, the blocked counter) changes only through ``set_path`` and ``compute``; nothing
    reads a clock, so the same inputs give the same commands.
    """

    def __init__(
        self,
        max_v: float = 0.26,
        max_w: float = 1.82,
        lookahead: float = 0.35,
        goal_tolerance: float = 0.25,
        robot_radius: float = 0.2,
        safety_margin: float = 0.12,
        sector_half_angle: float = math.radians(35.0),
        rotate_threshold: float = math.radians(50.0),
        slow_radius: float = 0.6,
        min_v: float = 0.05,
        blocked_after: int = 15,
        turn_gain: float = 2.0,
    ) -> None:
        self.max_v = float(max_v)
        self.max_w = float(max_w)
        self.lookahead = float(lookahead)
        self.goal_tolerance = float(goal_tolerance)
        self.robot_radius = float(robot_radius)
        # Stop when anything in the forward sector is nearer than this (measured from the lidar,
        # which sits at the robot centre), so the hull keeps safety_margin of clearance.
        self.safety_distance = self.robot_radius + float(safety_margin)
        self.sector_half_angle = float(sector_half_angle)
        self.rotate_threshold = float(rotate_threshold)
        self.slow_radius = float(slow_radius)
        self.min_v = float(min_v)
        self.blocked_after = int(blocked_after)
        self.turn_gain = float(turn_gain)
        self._path = np.zeros((0, 2))
        self._progress = 0
        self.blocked_count = 0

    # ------------------------------------------------------------------ path
    def set_path(self, waypoints) -> None:
        """Start following a new path (world waypoints in the robot's frame); resets progress and blocking."""
        pts = np.asarray(list(waypoints), dtype=float).reshape(-1, 2)
        self._path = pts
        self._progress = 0
        self.blocked_count = 0

    @property
    def path(self) -> list[tuple[float, float]]:
        return [(float(x), float(y)) for x, y in self._path]

    @property
    def goal(self):
        if len(self._path) == 0:
            return None
        return float(self._path[-1, 0]), float(self._path[-1, 1])

    def _lookahead_point(self, x: float, y: float) -> np.ndarray:
        path = self._path
        # Progress only moves forward, so a path that doubles back cannot pull the robot backwards.
        # It advances to the nearest waypoint within a short horizon ahead of the current one.
        horizon = path[self._progress : self._progress + 40]
        d = np.hypot(horizon[:, 0] - x, horizon[:, 1] - y)
        self._progress += int(np.argmin(d))
        rest = path[self._progress :]
        d = np.hypot(rest[:, 0] - x, rest[:, 1] - y)
        beyond = np.flatnonzero(d >= self.lookahead)
        return rest[beyond[0]] if beyond.size else rest[-1]

    # --------------------------------------------------------------- sensing
    def _sector_ranges(self, ranges: np.ndarray, angle_increment: float):
        """Beam angles in (-pi, pi] relative to the heading, and ranges with invalid readings as inf."""
        n = ranges.size
        ang = np.arange(n) * angle_increment
        ang = (ang + math.pi) % (2.0 * math.pi) - math.pi
        rng = np.where(np.isfinite(ranges) & (ranges > 0.0), ranges, np.inf)
        return ang, rng

    # --------------------------------------------------------------- control
    def compute(self, pose, ranges, angle_increment: float | None = None):
        """One control step: ``(v, w, status)`` for the pose ``(x, y, theta)`` and the current scan.

        Pure pursuit toward a lookahead point on the path (curvature 2 sin(alpha) / distance), rotate in
        place when the heading error exceeds ``rotate_threshold``, slow down within ``slow_radius`` of the
        goal. Reactive layer: if a beam in the forward sector reads less than the safety distance, forward
        motion stops and the robot turns toward the more open side. ``blocked_after`` obstructed calls
        with no forward motion in between (rotating in place does not count as progress) report
        "blocked" with a zero command so the caller replans.
        """
        x, y, theta = float(pose[0]), float(pose[1]), float(pose[2])
        if len(self._path) == 0:
            return 0.0, 0.0, ARRIVED
        gx, gy = self._path[-1]
        dist_goal = math.hypot(gx - x, gy - y)
        if dist_goal <= self.goal_tolerance:
            self.blocked_count = 0
            return 0.0, 0.0, ARRIVED

        tx, ty = self._lookahead_point(x, y)
        ld = max(math.hypot(tx - x, ty - y), 1e-6)
        alpha = wrap_angle(math.atan2(ty - y, tx - x) - theta)

        if abs(alpha) > self.rotate_threshold:
            # Turning on the spot first avoids wide arcs into walls when the path starts behind us.
            # The blocked count is kept, not reset: turning away from an obstacle and then back toward
            # the path would otherwise reset it every cycle and the robot would dither forever.
            w = math.copysign(min(self.max_w, self.turn_gain * abs(alpha)), alpha)
            return 0.0, w, FOLLOWING

        v = self.max_v * min(1.0, dist_goal / self.slow_radius)
        v *= max(0.0, math.cos(alpha))  # less speed while the heading is still off
        v = max(v, self.min_v)
        curvature = 2.0 * math.sin(alpha) / ld
        w = v * curvature
        if abs(w) > self.max_w:
            # Keep the curvature when the turn rate saturates, so the arc stays on the path.
            w = math.copysign(self.max_w, w)
            v = abs(w / curvature)

        if ranges is not None:
            rng = np.asarray(ranges, dtype=float).ravel()
            if rng.size:
                inc = angle_increment if angle_increment is not None else 2.0 * math.pi / rng.size
                ang, rng = self._sector_ranges(rng, inc)
                front = np.abs(ang) <= self.sector_half_angle
                nearest = float(rng[front].min()) if front.any() else math.inf
                if nearest < self.safety_distance:
                    self.blocked_count += 1
                    if self.blocked_count >= self.blocked_after:
                        return 0.0, 0.0, BLOCKED
                    return 0.0, self._turn_away(ang, rng), FOLLOWING
                # Ease off while approaching something, so a stop from full speed stays short.
                slow = (nearest - self.safety_distance) / self.safety_distance
                if slow < 1.0:
                    v *= max(slow, 0.25)
                    w = v * curvature  # v only shrank, so |w| stays within max_w
        self.blocked_count = 0  # only real forward motion clears a blockage
        return float(v), float(w), FOLLOWING

    def _turn_away(self, ang: np.ndarray, rng: np.ndarray) -> float:
        """Turn rate toward the more open side: compare mean clipped range left (0..90 deg) and right."""
        cap = 3.0 * self.safety_distance
        clipped = np.minimum(rng, cap)
        left = (ang > 0.0) & (ang <= math.pi / 2)
        right = (ang < 0.0) & (ang >= -math.pi / 2)
        lmean = float(clipped[left].mean()) if left.any() else 0.0
        rmean = float(clipped[right].mean()) if right.any() else 0.0
        turn = 0.5 * self.max_w
        return turn if lmean >= rmean else -turn
