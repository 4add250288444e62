"""Online calibration of the odometry's systematic heading drift (a worn or unequal wheel pair).

Wheel odometry turns by a constant amount per metre that the body does not turn: a 0.25 % difference of
the wheel radii on a 160 mm track is 0.016 rad/m (docs/slam.md, "Proposed default odometry noise").
Where scan matching pins the heading, the difference between the odometry's turn and the matched turn
over a step measures that drift; where it cannot (a corridor whose walls ahead are not mapped yet, the
matcher then follows the prediction), a prediction without the drift keeps the newly drawn walls
straight. This is the systematic-error part of odometry calibration (Borenstein and Feng's UMBmark
measures the same two wheel errors offline); here it is a weighted least-squares fit of

    odometry turn - matched turn = b * distance + noise

over consecutive fully matched scans, with noise variance ``(rot_frac * |odometry turn|)^2 +
match_sigma^2``: turning in place scrubs the wheels, so turning steps say little about ``b``.
"""
from __future__ import annotations

import math

__all__ = ["HeadingDrift"]


class HeadingDrift:
    """Estimate of the odometry's heading drift ``b`` (rad per metre travelled).

    ``add`` takes one step between two fully matched scans; ``rate`` is the estimate, 0 until
    ``min_m`` of such travel has been seen, and clipped to ``max_rate``. ``correct`` removes it from an
    odometry increment.
    """

    def __init__(self, min_m: float = 2.0, rot_frac: float = 0.1, match_sigma: float = math.radians(0.1),
                 max_rate: float = 0.1, max_residual: float = math.radians(3.0)) -> None:
        if min_m <= 0.0 or match_sigma <= 0.0 or max_rate <= 0.0:
            raise ValueError("HeadingDrift: min_m, match_sigma and max_rate must be positive")
        self.min_m = float(min_m)
        self.rot_frac = float(rot_frac)
        self.match_sigma = float(match_sigma)
        self.max_rate = float(max_rate)
        self.max_residual = float(max_residual)
        self._sdd = 0.0   # sum of w * d^2
        self._sdr = 0.0   # sum of w * d * r
        self.travel_m = 0.0
        self.steps = 0

    def add(self, dist: float, odom_turn: float, matched_turn: float) -> bool:
        """One step of ``dist`` m in which the odometry turned ``odom_turn`` and the matches ``matched_turn``
        (rad). A residual beyond ``max_residual`` (a slip, or a match that jumped) is ignored. Returns
        whether the step was used."""
        r = math.remainder(odom_turn - matched_turn, 2.0 * math.pi)
        if dist <= 1e-4 or abs(r) > self.max_residual:
            return False
        w = 1.0 / ((self.rot_frac * abs(odom_turn)) ** 2 + self.match_sigma ** 2)
        self._sdd += w * dist * dist
        self._sdr += w * dist * r
        self.travel_m += dist
        self.steps += 1
        return True

    @property
    def rate(self) -> float:
        """The drift in rad per metre (0 until ``min_m`` of matched travel)."""
        if self.travel_m < self.min_m or self._sdd <= 0.0:
            return 0.0
        return max(-self.max_rate, min(self.max_rate, self._sdr / self._sdd))

    def correct(self, step):
        """An odometry increment ``(dx, dy, dtheta)`` (body frame) without the estimated drift."""
        dx, dy, dth = step
        return (dx, dy, dth - self.rate * math.hypot(dx, dy))
