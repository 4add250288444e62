"""Simulated 2-D lidar: exact ray casting against wall segments and other robots' discs."""
from __future__ import annotations

import math

import numpy as np


class Lidar:
    """A 360-degree scanner; beam i points at theta + i * 2 pi / n_beams."""

    def __init__(self, segments, n_beams: int = 360, range_min: float = 0.12, range_max: float = 3.5,
                 sigma: float = 0.01, one_sided: bool = False):
        seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
        # one_sided: every segment has solid on its left (as world.geometry makes them), so from free
        # space a segment seen from its left can never be the first hit and is skipped.
        self.one_sided = bool(one_sided)
        # Zero-length segments have no well-defined intersection and hide nothing.
        keep = (seg[:, 2] != seg[:, 0]) | (seg[:, 3] != seg[:, 1])
        self.segments = seg[keep]
        self.n_beams = int(n_beams)
        self.range_min = float(range_min)
        self.range_max = float(range_max)
        self.sigma = float(sigma)
        a = np.arange(self.n_beams) * (2.0 * math.pi / self.n_beams)
        self._cos0, self._sin0 = np.cos(a), np.sin(a)
        s = self.segments
        self._bbox = np.column_stack([np.minimum(s[:, 0], s[:, 2]), np.minimum(s[:, 1], s[:, 3]),
                                      np.maximum(s[:, 0], s[:, 2]), np.maximum(s[:, 1], s[:, 3])])
        self._build_index()

    def _build_index(self) -> None:
        # Coarse grid of cells of side range_max; each cell lists the segments whose bbox comes within
        # range_max of the cell, so a scan only tests a short candidate list.
        self._cell = self.range_max
        if len(self.segments) == 0:
            self._lo = np.zeros(2)
            self._shape = (0, 0)
            self._index: list[np.ndarray] = []
            return
        self._lo = self._bbox[:, :2].min(axis=0)
        hi = self._bbox[:, 2:].max(axis=0)
        nx, ny = (np.floor((hi - self._lo) / self._cell).astype(int) + 1)
        self._shape = (int(nx), int(ny))
        self._index = []
        b = self._bbox
        for i in range(nx):
            cx0 = self._lo[0] + i * self._cell
            for j in range(ny):
                cy0 = self._lo[1] + j * self._cell
                ok = ((b[:, 0] <= cx0 + 2 * self._cell) & (b[:, 2] >= cx0 - self._cell)
                      & (b[:, 1] <= cy0 + 2 * self._cell) & (b[:, 3] >= cy0 - self._cell))
                self._index.append(np.flatnonzero(ok))

    def candidates(self, x: float, y: float) -> np.ndarray:
        """Indices of segments whose bbox lies within range_max of (x, y) (front faces only if one_sided)."""
        i = int(math.floor((x - self._lo[0]) / self._cell)) if self._shape[0] else -1
        j = int(math.floor((y - self._lo[1]) / self._cell)) if self._shape[1] else -1
        if 0 <= i < self._shape[0] and 0 <= j < self._shape[1]:
            idx = self._index[i * self._shape[1] + j]
        else:
            idx = np.arange(len(self.segments))
        b = self._bbox[idx]
        dx = np.maximum(np.maximum(b[:, 0] - x, x - b[:, 2]), 0.0)
        dy = np.maximum(np.maximum(b[:, 1] - y, y - b[:, 3]), 0.0)
        keep = dx * dx + dy * dy <= self.range_max * self.range_max
        if self.one_sided:
            sg = self.segments[idx]
            keep &= (sg[:, 2] - sg[:, 0]) * (y - sg[:, 1]) - (sg[:, 3] - sg[:, 1]) * (x - sg[:, 0]) < 0.0
        return idx[keep]

    def _cast_segments(self, x, y, theta, dx, dy, idx, best) -> None:
        n = self.n_beams
        seg = self.segments[idx]
        ax, ay = seg[:, 0] - x, seg[:, 1] - y
        bx, by = seg[:, 2] - x, seg[:, 3] - y
        ex, ey = bx - ax, by - ay
        # Only test each segment against the beams inside the angle it subtends (plus one beam of
        # margin either side): far fewer (beam, segment) pairs than all n_beams x K.
        unit = n / (2.0 * math.pi)
        fa = ((np.arctan2(ay, ax) - theta) * unit) % n
        fb = ((np.arctan2(by, bx) - theta) * unit) % n
        delta = (fb - fa + n / 2.0) % n - n / 2.0
        lo = fa + np.minimum(delta, 0.0)
        i0 = np.floor(lo).astype(np.int64)
        counts = np.ceil(lo + np.abs(delta)).astype(np.int64) - i0 + 1
        total = int(counts.sum())
        first = np.cumsum(counts) - counts
        k = np.repeat(np.arange(idx.size), counts)
        beam = (np.repeat(i0 - first, counts) + np.arange(total)) % n
        pdx, pdy = dx[beam], dy[beam]
        pax, pay = ax[k], ay[k]
        # Ray p + t d meets segment a + u e where t = (a x e) / (d x e), u = (a x d) / (d x e).
        denom = pdx * ey[k] - pdy * ex[k]
        u_num = pdy * pax - pdx * pay
        t_num = (ax * ey - ay * ex)[k]
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.one_sided:
                # Kept segments have the pose on their right, so t_num < 0: a hit needs denom < 0 and
                # 0 <= u <= 1 becomes denom <= u_num <= 0.
                ok = (denom < 0.0) & (u_num <= 0.0) & (u_num >= denom)
            else:
                u = u_num / denom
                ok = (u >= 0.0) & (u <= 1.0) & (t_num / denom >= 0.0)
            np.minimum.at(best, beam[ok], t_num[ok] / denom[ok])

    def ranges(self, pose, others=()) -> np.ndarray:
        """Exact noise-free distance to the first hit per beam (float64, inf when nothing is hit)."""
        x, y, theta = (float(p) for p in pose)
        c, s = math.cos(theta), math.sin(theta)
        dx = self._cos0 * c - self._sin0 * s
        dy = self._sin0 * c + self._cos0 * s
        best = np.full(self.n_beams, np.inf)
        idx = self.candidates(x, y)
        if idx.size:
            self._cast_segments(x, y, theta, dx, dy, idx, best)
        for ox, oy, r in others:
            fx, fy = x - float(ox), y - float(oy)
            # |f + t d|^2 = r^2 with |d| = 1: t = -b -/+ sqrt(b^2 - cc).
            b = fx * dx + fy * dy
            cc = fx * fx + fy * fy - float(r) * float(r)
            disc = b * b - cc
            hit = disc >= 0.0
            if not hit.any():
                continue
            sq = np.sqrt(np.where(hit, disc, 0.0))
            t0 = -b - sq
            # From inside a disc (cc < 0) the exit point is the return; otherwise the entry point.
            t_hit = np.where(cc < 0.0, -b + sq, t0)
            t_hit = np.where(hit & (t_hit >= 0.0), t_hit, np.inf)
            np.minimum(best, t_hit, out=best)
        return best

    def scan(self, pose, others=(), rng: np.random.Generator | None = None) -> np.ndarray:
        """Ranges (float32, n_beams); inf when nothing is within [range_min, range_max].

        ``others`` are (x, y, radius) discs of the other robots (not this one). With ``rng``, hits get
        Gaussian noise sigma; the rng draws n_beams normals per scan whatever is hit.
        """
        r = self.ranges(pose, others)
        valid = (r >= self.range_min) & (r <= self.range_max)
        if rng is not None and self.sigma > 0.0:
            r = r + rng.normal(0.0, self.sigma, self.n_beams)
        return np.where(valid, r, np.inf).astype(np.float32)
