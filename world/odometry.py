"""Wheel odometry: true motion in the body frame, corrupted by seeded noise, integrated from (0, 0, 0)."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mapcore.poses import compose, relative


@dataclass(frozen=True)
class OdometryNoise:
    """Noise levels, the scenario's ``odometry`` section. Defaults: a worn TurtleBot3 on a smooth floor
    (docs/slam.md says why); ``NO_NOISE`` is perfect odometry.

    alpha_trans: std of translation error as a fraction of the distance moved.
    alpha_rot: std of rotation error as a fraction of the rotation made.
    drift_rad_per_m: systematic heading error per metre moved (a constant bias, e.g. unequal wheels).
    slip_prob_per_m: chance of a wheel slip per metre moved.
    slip_max_m, slip_max_deg: a slip adds a uniform error up to these in translation and heading.
    """

    alpha_trans: float = 0.10
    alpha_rot: float = 0.10
    drift_rad_per_m: float = 0.015
    slip_prob_per_m: float = 0.03
    slip_max_m: float = 0.3
    slip_max_deg: float = 10.0


NO_NOISE = OdometryNoise(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


class Odometry:
    """Odometry of one robot; ``pose`` is in the robot's own frame, where its start pose is (0, 0, 0).

    ``start`` is the robot's true start pose in the world; it only serves ``ideal``.
    """

    def __init__(self, params: OdometryNoise, seed: int, start=(0.0, 0.0, 0.0)):
        self.params = params
        self.start = tuple(float(v) for v in start)
        self.rng = np.random.default_rng(seed)
        self.pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
        self.slips = 0

    def ideal(self, true_pose) -> tuple[float, float, float]:
        """The noise-free odometry for ``true_pose``: the true pose in the start frame."""
        return relative(self.start, true_pose)

    def update(self, prev_true_pose, new_true_pose) -> tuple[float, float, float]:
        """Integrate the corrupted motion prev -> new (true world poses); returns the odometry pose."""
        dx, dy, dth = relative(prev_true_pose, new_true_pose)
        dist = math.hypot(dx, dy)
        if dist > 0.0 or dth != 0.0:
            dx, dy, dth = self._corrupt(dx, dy, dth, dist)
        self.pose = compose(self.pose, (dx, dy, dth))
        return self.pose

    def _corrupt(self, dx, dy, dth, dist):
        p = self.params
        # Draw every random number every update so the stream does not depend on which noise is on.
        g = self.rng.standard_normal(3)
        u = self.rng.random(4)
        scale = 1.0 + p.alpha_trans * g[0]
        # Lateral error grows with distance too, so it is not only a scale error along the heading.
        ex, ey = dx * scale, dy * scale + p.alpha_trans * dist * g[1]
        eth = dth + p.alpha_rot * abs(dth) * g[2] + p.drift_rad_per_m * dist
        if u[0] < p.slip_prob_per_m * dist:
            self.slips += 1
            ang = 2.0 * math.pi * u[1]
            mag = p.slip_max_m * u[2]
            ex += mag * math.cos(ang)
            ey += mag * math.sin(ang)
            eth += math.radians(p.slip_max_deg) * (2.0 * u[3] - 1.0)
        return ex, ey, eth
