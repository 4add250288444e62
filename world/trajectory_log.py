"""One robot's poses over a run, as the evaluator keeps them: true pose and odometry at every lidar tick,
and the robot's own estimate for the ticks it reported one.

Rows live in numpy arrays that double as they fill: 80 bytes a row, where a dict of tuples per tick took
about 500 (30 robots over 7200 s of sim time: 86 MB against 540 MB in the world process). ATE
(world/evaluate.py ``ate``) and ``trajectories.csv.gz`` read the rows that have an estimate.
"""
from __future__ import annotations

import numpy as np


class TrajectoryLog:
    def __init__(self, capacity: int = 1024):
        self._ticks = np.zeros(capacity, dtype=np.int64)
        self._poses = np.full((capacity, 9), np.nan)  # true x, y, th; odometry x, y, th; estimate x, y, th
        self.n = 0

    def add(self, tick: int, truth, odom) -> None:
        """The true pose and odometry at lidar tick ``tick``. Ticks only grow; the same tick again (its
        inputs sent once more) replaces its row."""
        if self.n and tick == self._ticks[self.n - 1]:
            self._poses[self.n - 1, :6] = (*truth[:3], *odom[:3])
            return
        if self.n and tick < self._ticks[self.n - 1]:
            raise ValueError(f"tick {tick} is before the last one logged ({self._ticks[self.n - 1]})")
        if self.n == len(self._ticks):
            self._ticks = np.concatenate([self._ticks, np.zeros_like(self._ticks)])
            self._poses = np.concatenate([self._poses, np.full_like(self._poses, np.nan)])
        self._ticks[self.n] = tick
        self._poses[self.n, :6] = (*truth[:3], *odom[:3])
        self.n += 1

    def has(self, tick: int) -> bool:
        return self._row(tick) is not None

    def set_estimate(self, tick: int, pose) -> bool:
        """The robot's estimate at ``tick``; False (and nothing kept) if that tick was not logged."""
        row = self._row(tick)
        if row is None:
            return False
        self._poses[row, 6:] = pose[:3]
        return True

    def matched(self):
        """(ticks, truth, estimate, odometry) of the rows with an estimate, in tick order: (n,) and (n, 3)."""
        p = self._poses[:self.n]
        ok = ~np.isnan(p[:, 6])
        return self._ticks[:self.n][ok], p[ok, 0:3], p[ok, 6:9], p[ok, 3:6]

    def _row(self, tick: int):
        i = int(np.searchsorted(self._ticks[:self.n], tick))
        return i if i < self.n and self._ticks[i] == tick else None
