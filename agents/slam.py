"""Per-robot SLAM front end: odometry prediction, scan-to-map matching, gated correction, mapping.

``PoseTracker`` owns the robot's pose estimate and writes the robot's ``LogOddsGrid``. Each scan:

1. predict: the estimate moves by the odometry increment since the previous call (a step the drive
   cannot make is a wheel slip: its translation is replaced by the previous step's);
2. match: the scan is matched against a likelihood pyramid of the map around the prediction
   (``agents.scanmatch.match``: Olson 2009 correlative search, Hector-style Gauss-Newton, a sub-cell
   point-to-line finish and the jump support test);
3. gate: an accepted match replaces the prediction; a degenerate one (corridor) corrects only the
   well-constrained directions; any other rejection keeps the prediction (odometry);
4. map: the scan is inserted at the estimate at the first scan and then only after >= 0.1 m or 5 deg
   of motion since the last insertion, so a standing robot does not re-weight its own noise; after a
   low score or a refused jump it waits a few scans, and along a corridor it holds scans the map
   already explains.

Only odometry and lidar go in: the tracker never sees a true pose. ``SlamConfig`` (agents/slam_config.py)
holds the settings, and its defaults are the robot's. docs/slam.md has the design.
"""
from __future__ import annotations

import math
import time
from collections import deque

import numpy as np

from agents import scanmatch
from agents.mapping import LogOddsGrid
from agents.slam_config import SlamConfig
from mapcore.grid import GridMeta, sparse_cells, uncrop, unsparse_cells
from mapcore.poses import compose, relative, wrap_angle

__all__ = ["PoseTracker", "SlamConfig", "compose", "relative"]

# The field window is rebuilt after a map insertion or when the prediction has moved this far from its
# centre; it reaches this much beyond the lidar's range and the search window.
RECENTRE_M = 0.4
# Per-call timings kept for ``stats`` and the benches, the latest this many of each: a robot's process
# may run for days, and at 5 scans a second this is over two hours of them.
TIMES_KEPT = 50_000


class PoseTracker:
    """Scan-to-map pose tracking for one robot, writing into ``grid``.

    ``update(odom_pose, ranges)`` returns the new estimate (x, y, theta) in the robot frame. NaN beams
    (teammates masked by the robot) are ignored by both the matcher and the map. ``pose`` is the latest
    estimate; ``stats`` counts matches by gate reason and times the parts (wall ms, for the bench only).
    """

    def __init__(self, grid: LogOddsGrid, config: SlamConfig | None = None) -> None:
        self.grid = grid
        self.config = config or SlamConfig()
        self._last_step = (0.0, 0.0, 0.0)  # last plausible odometry increment, in the body frame
        self._pose: tuple[float, float, float] | None = None
        self._last_odom = None
        self._last_insert = None
        self._skipped = 0
        self._half_m = self.config.range_max + self.config.search_xy + RECENTRE_M + 0.1
        self._field = None  # (levels, meta, centre, occupied cells, surfels) of the local window
        self.last_result: scanmatch.MatchResult | None = None
        self._counts: dict[str, int] = {}
        self._times: dict[str, deque[float]] = {k: deque(maxlen=TIMES_KEPT) for k in (
            "match_ms", "match_cpu_ms", "field_ms", "insert_ms", "update_ms")}
        self.inserts = 0
        self.map_changes = 0  # insertions: the map the robot sends changed
        # Sub-cell wall model (docs/slam.md "Sub-cell finish"): per cell, the sum of the offsets of the end
        # points that fell into it from the cell centre, and their count.
        self._hits = np.zeros((3, grid.size, grid.size), dtype=np.float32)  # sum dx, sum dy, count
        # Travel since the last fully constrained match: the map hold's trigger, and what the teammate fixes
        # weigh the estimate's drift by.
        self._unconstrained_m = 0.0
        self._weak_now = None  # weak direction of this scan's match, when it was degenerate with one

    def __getstate__(self):  # saved with the robot (protocol/snapshot.py): the hits' observed window, no cache
        state = dict(self.__dict__)
        state["_hits"] = sparse_cells(self._hits, self.grid._touched)  # hits end beams: inside
        state["_field"] = None
        return state

    def __setstate__(self, state):
        hits = state["_hits"]  # sparse_cells' 4 items; crop_box's 3 in snapshots before it
        state["_hits"] = uncrop(hits, np.float32) if len(hits) == 3 else unsparse_cells(hits, np.float32)
        state["_times"] = {k: deque(v, maxlen=TIMES_KEPT) for k, v in state["_times"].items()}  # lists before
        self.__dict__.update(state)

    # ------------------------------------------------------------------ state
    @property
    def pose(self) -> tuple[float, float, float]:
        return self._pose if self._pose is not None else (0.0, 0.0, 0.0)

    @property
    def stats(self) -> dict:
        """Gate outcome counts (``accepted``, ``partial``, and one key per rejection reason), insertions,
        and the mean and median of each timing in ms (over the latest TIMES_KEPT calls)."""
        out: dict = dict(self._counts)
        out["inserts"] = self.inserts
        for k, v in self._times.items():
            if v:
                out[k.replace("_ms", "_mean_ms")] = float(np.mean(v))
                out[k.replace("_ms", "_median_ms")] = float(np.median(v))
        return out

    @property
    def times(self) -> dict[str, deque[float]]:
        """Raw per-call timings in ms, the latest TIMES_KEPT of each (match_ms only for calls that ran the
        matcher)."""
        return self._times

    @property
    def weak_direction(self):
        """The unit weak direction (this frame) of the last scan's match when it was degenerate with one
        weak translation, else None."""
        return self._weak_now

    @property
    def unconstrained_m(self) -> float:
        """Travel since the last fully constrained match: how far the estimate may have drifted."""
        return self._unconstrained_m

    # ------------------------------------------------------------------ update
    def update(self, odom_pose, ranges) -> tuple[float, float, float]:
        """Predict from the odometry increment, match the scan, apply the gate, maybe insert the scan."""
        cfg = self.config
        t_start = time.perf_counter()
        odom = tuple(float(v) for v in odom_pose)
        ranges = np.asarray(ranges, dtype=np.float64).ravel()
        if self._pose is None:
            # First scan: the map starts at the odometry pose (0, 0, 0 at the start).
            self._pose = odom
            self._last_odom = odom
            self._insert(ranges)
            self._count("init")
            self._times["update_ms"].append((time.perf_counter() - t_start) * 1e3)
            return self._pose
        step = relative(self._last_odom, odom)
        self._last_odom = odom
        if self._implausible(step):
            # A wheel slip: the wheels report motion the body did not make. The matcher corrects it where
            # the scene constrains the pose, but in a corridor nothing would, so predict the body's
            # translation from its previous increment instead and keep only the odometry rotation (the
            # heading is constrained even in a corridor).
            lx, ly, _ = self._last_step
            step = (lx, ly, step[2])
            self._count("slip_suspected")
        self._last_step = step
        self._unconstrained_m += math.hypot(step[0], step[1])
        prior = compose(self._pose, step)
        pose = prior
        low_score = False
        hold = False
        weak = None
        # A correction the map does not support (scanmatch.jump_support): the estimate keeps the prior
        # along it, and the scan waits, as after a low score, so that a wrong jump is not drawn into the map.
        refused = False
        pts, _ = scanmatch.scan_points(ranges, self._inc(ranges), cfg.range_min, cfg.range_max)
        levels, meta, occ, surfels = self._field_for(prior)
        if occ < cfg.min_map_cells:
            self._count("no_map")
        else:
            t0, c0 = time.perf_counter(), time.process_time()
            res = scanmatch.match(levels, meta, pts, prior, cfg.search_xy, cfg.search_th, cfg.match,
                                  surfels=surfels)
            self._times["match_ms"].append((time.perf_counter() - t0) * 1e3)
            # CPU time as well: on a shared machine wall time also counts other processes' turns.
            self._times["match_cpu_ms"].append((time.process_time() - c0) * 1e3)
            self.last_result = res
            refused = res.jump_refused and (res.accepted or res.reason == "degenerate")
            if res.accepted:
                pose = res.pose
                self._count("accepted")
                self._unconstrained_m = 0.0
            elif res.reason == "degenerate":
                pose = res.constrained_pose
                self._count("partial")
                # The one weak translation (unit, world frame), or None when both are weak.
                dirs = [v for v in np.asarray(res.free_dirs[:2].T, dtype=np.float64) if np.linalg.norm(v) > 0.5]
                weak = dirs[0] / np.linalg.norm(dirs[0]) if len(dirs) == 1 else None
                # Map hold (docs/slam.md): after hold_after_m without a full match, a scan the map still
                # explains is not inserted, so the walls and jambs ahead stay where a well-localised scan
                # put them rather than where the along-corridor drift puts them.
                hold = res.score >= cfg.hold_min_score and self._unconstrained_m > cfg.hold_after_m
            else:
                self._count(res.reason)
                low_score = res.reason == "low_score"
        if refused:
            self._count("jump_refused")
        self._pose = (pose[0], pose[1], wrap_angle(pose[2]))
        self._weak_now = weak
        if self._moved_enough():
            # A low score may mean the prediction is off (a slip beyond the window): inserting then would
            # draw a displaced copy of the walls. After a few such scans the robot is most likely in new
            # space the map does not cover yet, so it maps anyway rather than stay blind.
            if (low_score or refused) and self._skipped < cfg.max_skipped_inserts:
                self._skipped += 1
            elif hold:
                self._count("held")
            else:
                self._insert(ranges)
        self._times["update_ms"].append((time.perf_counter() - t_start) * 1e3)
        return self._pose

    def fix_along_weak(self, pose, gain: float) -> None:
        """Take a position fix from outside (``agents.matefix.fix_tracked``): the estimate
        moves to ``pose`` and the unconstrained travel shrinks as the fix's variance did."""
        self._pose = (float(pose[0]), float(pose[1]), wrap_angle(float(pose[2])))
        self._unconstrained_m *= max(0.0, 1.0 - float(gain))
        self._count("mate_fixes")

    # ------------------------------------------------------------------ helpers
    def _inc(self, ranges) -> float:
        """Beam spacing: the scan is one full turn."""
        return 2.0 * math.pi / max(1, ranges.size)

    def _count(self, key: str) -> None:
        self._counts[key] = self._counts.get(key, 0) + 1

    def _implausible(self, step) -> bool:
        """Odometry increment a differential drive cannot make in one scan period: too long, or sideways
        (the body cannot move sideways; curvature within one period accounts for |dx * dtheta| / 2).
        Motion is commanded without acceleration limits, so a step may jump from 0 to full speed."""
        dx, dy, dth = step
        return (math.hypot(dx, dy) > self.config.max_step_m
                or abs(dy) > self.config.max_lateral_m + 0.5 * abs(dx * dth))

    def _moved_enough(self) -> bool:
        d = relative(self._last_insert, self._pose)
        return math.hypot(d[0], d[1]) >= self.config.insert_dist or abs(d[2]) >= self.config.insert_angle

    def _insert(self, ranges) -> None:
        """The scan into the map and the sub-cell means at the estimate."""
        t0 = time.perf_counter()
        cfg = self.config
        self.grid.update(self._pose, ranges, self._inc(ranges), range_max=cfg.range_max, range_min=cfg.range_min)
        self._add_hits(ranges, self._pose)
        self._times["insert_ms"].append((time.perf_counter() - t0) * 1e3)
        self._last_insert = self._pose
        self._skipped = 0
        self.inserts += 1
        self.map_changes += 1
        self._field = None

    def _add_hits(self, ranges, pose) -> None:
        """Accumulate the end points of the scan's hits (the cells ``grid.update`` marks) per cell."""
        g = self.grid
        n = g.size
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(ranges) & (ranges > self.config.range_min) & (ranges <= self.config.range_max)
        idx = np.flatnonzero(ok)
        if idx.size == 0:
            return
        x, y, th = pose
        a = th + idx * self._inc(ranges)
        r = ranges[idx]
        res = g.resolution
        ex = x + r * np.cos(a) - g.meta.origin_x
        ey = y + r * np.sin(a) - g.meta.origin_y
        c = np.floor(ex / res).astype(np.int64)
        rr = np.floor(ey / res).astype(np.int64)
        inside = (c >= 0) & (c < n) & (rr >= 0) & (rr < n)
        c, rr, ex, ey = c[inside], rr[inside], ex[inside], ey[inside]
        np.add.at(self._hits[0], (rr, c), ex - (c + 0.5) * res)
        np.add.at(self._hits[1], (rr, c), ey - (rr + 0.5) * res)
        np.add.at(self._hits[2], (rr, c), 1.0)

    def _field_for(self, prior):
        """Side-aware likelihood pyramid and sub-cell model of the map window around ``prior`` (cached
        between insertions): (levels, meta, occupied cells, surfels)."""
        f = self._field
        if f is not None and math.hypot(prior[0] - f[2][0], prior[1] - f[2][1]) <= RECENTRE_M:
            return f[0], f[1], f[3], f[4]
        t0 = time.perf_counter()
        cfg = self.config
        g = self.grid
        res = g.resolution
        n = g.size
        half = int(math.ceil(self._half_m / res))
        r, c = g.cell_of(prior[0], prior[1])
        r0, r1 = max(0, r - half), min(n, r + half + 1)
        c0, c1 = max(0, c - half), min(n, c + half + 1)
        lo = g.logodds[r0:r1, c0:c1]
        occ = int(np.count_nonzero(lo >= g.occ_threshold))
        masks = scanmatch.face_masks(lo, g.occ_threshold, g.free_threshold, reach=cfg.face_reach)
        field0 = scanmatch.directional_fields(lo, res, cfg.sigma_m, faces=masks)
        levels = scanmatch.build_pyramid(field0, cfg.match.n_levels)
        meta = GridMeta(res, g.meta.origin_x + c0 * res, g.meta.origin_y + r0 * res)
        hx, hy, hn = self._hits[:, r0:r1, c0:c1]
        cnt = np.maximum(hn, 1.0)
        surfels = scanmatch.surfel_model(masks, hx / cnt, hy / cnt, meta)
        self._field = (levels, meta, (prior[0], prior[1]), occ, surfels)
        self._times["field_ms"].append((time.perf_counter() - t0) * 1e3)
        return levels, meta, occ, surfels
