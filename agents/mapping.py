"""Local occupancy mapping: a log-odds grid updated from lidar scans.

The thesis robots ran gmapping, which keeps a per-cell occupancy probability and publishes a ternary
ROS OccupancyGrid. This grid does the mapping half of that (the pose comes from the robot's own
estimate): every scan adds inverse-sensor-model log-odds along each beam, and ``to_grid`` turns the
belief into the ternary int8 grid of docs/architecture.md that is sent to central.
"""
from __future__ import annotations

import math

import numpy as np

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta, cell_to_world, crop_box, uncrop, world_to_cell

__all__ = ["LogOddsGrid"]


class LogOddsGrid:
    """Square log-odds occupancy grid centred on the robot's start pose (the robot-frame origin).

    Cell (0, 0) is the lower-left cell, so the frame origin (0, 0) lies at the centre of the grid.
    Ternary thresholds (``to_grid``): a cell is OCCUPIED when its log-odds is >= ``occ_threshold``
    (0.6, p ~ 0.65: one hit already counts, one hit followed by one pass-through does not), FREE when
    it is <= ``free_threshold`` (-0.35, p ~ 0.41: one pass-through suffices), UNKNOWN in between,
    which includes never-observed cells (log-odds 0).
    """

    def __init__(
        self,
        size_m: float = 64.0,
        resolution: float = 0.05,
        l_occ: float = 0.85,
        l_free: float = -0.4,
        l_max: float = 4.0,
        occ_threshold: float = 0.6,
        free_threshold: float = -0.35,
    ) -> None:
        n = int(round(size_m / resolution))
        self.resolution = float(resolution)
        self.size = n
        half = n * self.resolution / 2.0
        self.meta = GridMeta(self.resolution, -half, -half)
        self.logodds = np.zeros((n, n), dtype=np.float32)
        self.l_occ = float(l_occ)
        self.l_free = float(l_free)
        self.l_max = float(l_max)
        self.occ_threshold = float(occ_threshold)
        self.free_threshold = float(free_threshold)
        # Bounding box of every cell ever updated, so known_bbox only scans that window instead of
        # the whole 1280 x 1280 array. (r0, r1, c0, c1) inclusive, or None before the first update.
        self._touched: tuple[int, int, int, int] | None = None

    def __getstate__(self):  # saved with the robot (protocol/snapshot.py): only the observed window
        state = dict(self.__dict__)
        state["logodds"] = crop_box(self.logodds, self._touched)
        return state

    def __setstate__(self, state):
        state["logodds"] = uncrop(state["logodds"], np.float32)
        self.__dict__.update(state)

    # ------------------------------------------------------------------ update
    def update(
        self,
        pose,
        ranges,
        angle_increment: float | None = None,
        range_max: float = 3.5,
        range_min: float = 0.0,
    ) -> None:
        """Integrate one lidar scan taken at ``pose`` = (x, y, theta) in this grid's frame.

        Beam i points at ``theta + i * angle_increment`` (beam 0 straight ahead, counter-clockwise).
        A finite reading <= range_max is a hit: the cells the beam crosses get ``l_free`` once each and
        the end cell gets ``l_occ``. A reading of inf (or beyond range_max) saw nothing, so the beam is
        free out to range_max with no hit. NaN and readings <= range_min are dropped as invalid.
        """
        ranges = np.asarray(ranges, dtype=np.float64).ravel()
        nb = ranges.size
        if nb == 0:
            return
        if angle_increment is None:
            angle_increment = 2.0 * math.pi / nb
        x, y, theta = float(pose[0]), float(pose[1]), float(pose[2])

        valid = ~np.isnan(ranges) & (ranges > range_min)
        if not valid.any():
            return
        angles = theta + np.arange(nb)[valid] * float(angle_increment)
        rng = ranges[valid]
        hit = np.isfinite(rng) & (rng <= range_max)
        length = np.where(hit, rng, range_max)

        res = self.resolution
        step = res / 2.0  # half a cell, so no crossed cell is skipped on a diagonal
        k = int(math.ceil(range_max / step)) + 1
        t = np.arange(k) * step
        cos_a = np.cos(angles)
        sin_a = np.sin(angles)

        # Cells of every sample along every beam, as (beam, sample) arrays of grid indices.
        inv = 1.0 / res
        cx = (x - self.meta.origin_x) * inv
        cy = (y - self.meta.origin_y) * inv
        cols = np.floor(cx + np.outer(cos_a, t) * inv).astype(np.int32)
        rows = np.floor(cy + np.outer(sin_a, t) * inv).astype(np.int32)
        end_c = np.floor(cx + cos_a * length * inv).astype(np.int32)
        end_r = np.floor(cy + sin_a * length * inv).astype(np.int32)

        # Free samples: strictly before the end point, and never the end cell of a hit (that cell
        # gets l_occ; clearing it too would cancel the hit).
        free = t[None, :] < length[:, None]
        free &= ~(hit[:, None] & (rows == end_r[:, None]) & (cols == end_c[:, None]))
        # A straight beam sampled outward never re-enters a cell it left, so dropping samples equal
        # to the previous sample's cell removes every duplicate within a beam.
        same = np.zeros_like(free)
        same[:, 1:] = (rows[:, 1:] == rows[:, :-1]) & (cols[:, 1:] == cols[:, :-1])
        free &= ~same

        fr = rows[free]
        fc = cols[free]
        hr = end_r[hit]
        hc = end_c[hit]
        n = self.size
        inside = (fr >= 0) & (fr < n) & (fc >= 0) & (fc < n)
        fr, fc = fr[inside], fc[inside]
        inside = (hr >= 0) & (hr < n) & (hc >= 0) & (hc < n)
        hr, hc = hr[inside], hc[inside]
        if fr.size == 0 and hr.size == 0:
            return

        # Accumulate in a local window around the robot with bincount (fast, and sums several beams
        # crossing the same cell, which is the intended evidence count), then add it in one slice.
        all_r = np.concatenate([fr, hr])
        all_c = np.concatenate([fc, hc])
        r0, r1 = int(all_r.min()), int(all_r.max())
        c0, c1 = int(all_c.min()), int(all_c.max())
        h, w = r1 - r0 + 1, c1 - c0 + 1
        delta = np.bincount((fr - r0) * w + (fc - c0), minlength=h * w).astype(np.float32) * self.l_free
        delta += np.bincount((hr - r0) * w + (hc - c0), minlength=h * w).astype(np.float32) * self.l_occ
        win = self.logodds[r0 : r1 + 1, c0 : c1 + 1]
        delta = delta.reshape(h, w)
        win += delta
        np.clip(win, -self.l_max, self.l_max, out=win)

        self._touch(r0, r1, c0, c1)

    # ----------------------------------------------------------------- queries
    def _ternary(self, lo: np.ndarray) -> np.ndarray:
        out = np.full(lo.shape, UNKNOWN, dtype=np.int8)
        out[lo <= self.free_threshold] = FREE
        out[lo >= self.occ_threshold] = OCCUPIED
        return out

    def to_grid(self) -> np.ndarray:
        """The whole grid as ternary int8 (-1 unknown, 0 free, 100 occupied); thresholds in the class doc."""
        return self._ternary(self.logodds)

    def known_bbox(self):
        """Inclusive (r0, r1, c0, c1) of the cells that are known (free or occupied), or None."""
        if self._touched is None:
            return None
        a, b, c, d = self._touched
        lo = self.logodds[a : b + 1, c : d + 1]
        known = (lo <= self.free_threshold) | (lo >= self.occ_threshold)
        rows = np.flatnonzero(known.any(axis=1))
        if rows.size == 0:
            return None
        cols = np.flatnonzero(known.any(axis=0))
        return a + int(rows[0]), a + int(rows[-1]), c + int(cols[0]), c + int(cols[-1])

    def _touch(self, r0: int, r1: int, c0: int, c1: int) -> None:
        """Widen the box of updated cells by rows r0..r1, columns c0..c1 (inclusive)."""
        if self._touched is None:
            self._touched = (r0, r1, c0, c1)
        else:
            a, b, c, d = self._touched
            self._touched = (min(a, r0), max(b, r1), min(c, c0), max(d, c1))

    def clear_disc(self, x: float, y: float, radius: float) -> None:
        """Mark the cells within ``radius`` of (x, y) free: the robot stands there, and its lidar cannot
        see the floor under itself (nor can teammates, who leave it out of their scans)."""
        res = self.resolution
        r, c = world_to_cell(self.meta, x, y)
        k = int(math.ceil(radius / res))
        r0, r1 = max(r - k, 0), min(r + k + 1, self.logodds.shape[0])
        c0, c1 = max(c - k, 0), min(c + k + 1, self.logodds.shape[1])
        if r0 >= r1 or c0 >= c1:
            return
        rr, cc = np.mgrid[r0:r1, c0:c1]
        cx, cy = cell_to_world(self.meta, rr, cc)
        inside = np.hypot(cx - x, cy - y) <= radius
        win = self.logodds[r0:r1, c0:c1]
        win[inside] = np.minimum(win[inside], -self.l_max)
        self._touch(r0, r1 - 1, c0, c1 - 1)

    def crop_known(self, margin: int = 0):
        """The ternary grid cropped to the known bbox grown by ``margin`` cells, with its GridMeta.

        Sending only the known window keeps the map message small. With nothing known yet the grid is
        empty (shape (0, 0)) and the meta is this grid's meta.
        """
        bbox = self.known_bbox()
        if bbox is None:
            return np.zeros((0, 0), dtype=np.int8), self.meta
        r0, r1, c0, c1 = bbox
        n = self.size
        r0, c0 = max(0, r0 - margin), max(0, c0 - margin)
        r1, c1 = min(n - 1, r1 + margin), min(n - 1, c1 + margin)
        grid = self._ternary(self.logodds[r0 : r1 + 1, c0 : c1 + 1])
        res = self.resolution
        meta = GridMeta(res, self.meta.origin_x + c0 * res, self.meta.origin_y + r0 * res)
        return grid, meta

    def cell_of(self, x: float, y: float):
        """(row, col) of a world point in this grid's frame."""
        return world_to_cell(self.meta, x, y)
