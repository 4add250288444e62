"""Per-robot SLAM front end: odometry prediction, scan-to-map matching, gated correction, mapping.

``PoseTracker`` owns the robot's pose estimate and writes the robot's ``LogOddsGrid``. Each scan:

1. predict: the estimate moves by the odometry increment since the previous call;
2. match: the scan is matched against a likelihood pyramid of the map around the prediction
   (``agents.scanmatch.match``: Olson 2009 correlative search, Hector-style Gauss-Newton);
3. gate: an accepted match replaces the prediction; a degenerate one (corridor) corrects only the
   well-constrained directions; any other rejection keeps the prediction (odometry);
4. map: the scan is inserted at the estimate at the first scan and then only after >= 0.1 m or 5 deg
   of motion since the last insertion, so a standing robot does not re-weight its own noise.

Only odometry and lidar go in: the tracker never sees a true pose. docs/slam.md has the design.
"""
from __future__ import annotations

import math
import time
from collections import deque

import numpy as np

from agents import loopclosure, scanmatch
from agents.mapping import LogOddsGrid
from agents.odomcal import HeadingDrift
from agents.posegraph import PoseGraph, edge_information
from mapcore.grid import GridMeta

from mapcore.poses import compose, relative, wrap_angle

__all__ = ["PoseTracker", "compose", "relative"]


class PoseTracker:
    """Scan-to-map pose tracking for one robot, writing into ``grid``.

    ``update(odom_pose, ranges)`` returns the new estimate (x, y, theta) in the robot frame. NaN beams
    (teammates masked by the robot) are ignored by both the matcher and the map. ``pose`` is the latest
    estimate; ``stats`` counts matches by gate reason and times the parts (wall ms, for the bench only).
    """

    def __init__(
        self,
        grid: LogOddsGrid,
        range_max: float = 3.5,
        range_min: float = 0.12,
        angle_increment: float | None = None,
        search_xy: float = 0.35,
        search_th: float = math.radians(12.0),
        sigma_m: float = 0.05,
        insert_dist: float = 0.1,
        insert_angle: float = math.radians(5.0),
        min_map_cells: int = 40,
        use_partial: bool = True,
        side_aware: bool = True,
        max_skipped_inserts: int = 3,
        max_step_m: float = 0.26 * 0.2 + 0.015,
        max_lateral_m: float = 0.015,
        max_jump_m: float = 0.035,
        params: scanmatch.MatchParams | None = None,
        subcell: bool = True,
        fuse_weak: bool = False,
        odom_sigma_frac: float = 0.1,
        slip_sigma_m: float = 0.1,
        hold_after_m: float = 0.25,
        hold_min_score: float = 0.75,
        loop_closure: bool = False,
        loop: loopclosure.LoopParams | None = None,
        face_reach: int = 1,
        known_skip: float = 0.0,
        hits_cap: int = 0,
        map_freeze: float = 0.0,
        map_freeze_occ: float | None = None,
        match_freeze: float = 0.0,
        backprop: bool = False,
        backprop_min_m: float = 0.03,
        backprop_ok_rate: float = 0.1,
        backprop_min_drift_m: float = 1.0,
        odom_calibration: bool = False,
        creep_window: int = 0,
        facing: bool = False,
        mate_fix: bool = False,
    ) -> None:
        self.grid = grid
        self.range_max = float(range_max)
        self.range_min = float(range_min)
        self.angle_increment = angle_increment
        self.search_xy = float(search_xy)
        self.search_th = float(search_th)
        self.sigma_m = float(sigma_m)
        self.insert_dist = float(insert_dist)
        self.insert_angle = float(insert_angle)
        self.min_map_cells = int(min_map_cells)
        self.use_partial = bool(use_partial)
        self.side_aware = bool(side_aware)
        # A cell is a wall face for a beam direction when free space lies within face_reach cells of it on
        # that side. 1 (the cell right at the free space) since session 3: 2 also made the cell behind it
        # a face, and the team bench's office maps were 0.006 / 0.044 worse for it (docs/slam.md).
        self.face_reach = int(face_reach)
        self.max_skipped_inserts = int(max_skipped_inserts)
        self.params = params or scanmatch.MatchParams()
        self.max_step_m = float(max_step_m)
        self.max_lateral_m = float(max_lateral_m)
        self.max_jump_m = float(max_jump_m)
        self._last_step = (0.0, 0.0, 0.0)  # last plausible odometry increment, in the body frame
        self._pose: tuple[float, float, float] | None = None
        self._last_odom = None
        self._last_insert = None
        self._skipped = 0
        # Local field window: rebuilt after a map insertion or when the prediction leaves its middle.
        self._recentre_m = 0.4
        self._half_m = self.range_max + self.search_xy + self._recentre_m + 0.1
        self._field = None  # (levels, meta, centre, occupied cells)
        self.last_result: scanmatch.MatchResult | None = None
        self._counts: dict[str, int] = {}
        self._times: dict[str, list[float]] = {"match_ms": [], "match_cpu_ms": [], "field_ms": [], "insert_ms": [], "update_ms": []}
        self.inserts = 0
        # Sub-cell wall model (docs/slam.md "Sub-cell refinement"): per cell, the sum of the offsets of
        # the end points that fell into it from the cell centre, and their count.
        self.subcell = bool(subcell)
        self._hits = None  # (3, n, n) float32: sum dx, sum dy, count
        # Translation covariance (2x2, m^2) of the estimate relative to the map, for the weak-direction
        # fusion: grows with odometry (odom_sigma_frac of each step's length, a robot-side assumption about
        # its wheels, not the world's noise), shrinks with matches.
        self.fuse = bool(fuse_weak) and self.subcell
        self.odom_sigma_frac = float(odom_sigma_frac)
        self.slip_sigma_m = float(slip_sigma_m)
        self._cov = np.zeros((2, 2))
        self.last_fusion: list[scanmatch.WeakFusion] = []
        # Map hold (docs/slam.md): after hold_after_m of travel without a fully constrained match, scans
        # are not inserted as long as the map still explains them (score >= hold_min_score), so that the
        # walls and jambs ahead stay where a well-localised scan put them.
        self.hold_after_m = float(hold_after_m)
        self.hold_min_score = float(hold_min_score)
        self._unconstrained_m = 0.0
        # Pose graph (docs/slam.md "Loop closure"): a node per map insertion with its scan; chain edges
        # from the estimate, loose along the weak direction of degenerate stretches; loop edges from
        # matching against old nodes' submaps. After an optimisation that moves the nodes, the map is
        # re-rendered from the scans.
        self.loop_closure = bool(loop_closure)
        self.loop = loop or loopclosure.LoopParams()
        self.graph = PoseGraph()
        self._scans: list[np.ndarray] = []
        self._edge_du = 0.0            # travel not fully matched (degenerate or unmatched) since the last node
        self._weak_dir = None          # world-frame weak direction of the latest degenerate match
        self._weak_now = None          # the same, only when this scan's match was that degenerate match
        self._edge_weak = None         # weak direction over the loose steps since the last node (None: any)
        self._dead = (0.0, 0.0, 0.0)   # the predictions chained (odometry after the slip check)
        self._dead_at_node = None
        self._snapped = False          # a match moved the estimate more than loop.snap_m since the last node
        self._snap_m = 0.0             # the largest such move since the last node
        # Write protection (docs/slam.md, session 5; both off at 0): a scan whose matched points the map
        # already explains (inlier share >= known_skip) is not inserted, and a cell's sub-cell mean stops
        # taking end points after hits_cap of them, as the grid's l_freeze stops its log-odds.
        self.known_skip = float(known_skip)
        self.hits_cap = int(hits_cap)
        if map_freeze > 0.0:
            grid.l_freeze = float(map_freeze)
            grid.l_freeze_occ = float(map_freeze if map_freeze_occ is None else map_freeze_occ)
        # The map the matcher reads. With match_freeze it is a second, write-protected grid that takes the
        # same insertions, so later scans drawn at a displaced pose cannot make a displaced copy for the
        # matcher to lock onto, while the robot's own map (the one it sends) keeps the usual evidence.
        self.match_grid = grid
        if match_freeze > 0.0:
            self.match_grid = LogOddsGrid(size_m=grid.size * grid.resolution, resolution=grid.resolution,
                                          l_occ=grid.l_occ, l_free=grid.l_free, l_max=grid.l_max,
                                          occ_threshold=grid.occ_threshold, free_threshold=grid.free_threshold,
                                          l_freeze=match_freeze)
        # Snap back-propagation (docs/slam.md, session 6; off by default). Drift-prone travel: every step
        # that a full match did not constrain, and backprop_ok_rate of each fully matched one; the
        # odometry's random walk grows with it. Every insertion keeps the drift-prone travel at which it
        # was made, every cell the least of its hits'. A correction of at least backprop_min_m onto cells
        # drawn at least backprop_min_drift_m of drift-prone travel ago (the median over the matched
        # points: the reference) says how far the estimate drifted since: each insertion made after the
        # reference moves by its share of that drift (a random walk pinned at both ends: its mean grows
        # linearly with the drift-prone travel), and the map is redrawn from every insertion. The moved
        # insertions and the robot are then as well placed as the reference.
        self.backprop = bool(backprop)
        self.backprop_min_m = float(backprop_min_m)
        self.backprop_ok_rate = float(backprop_ok_rate)
        self.backprop_min_drift_m = float(backprop_min_drift_m)
        self._excursion: list[list] = []  # every insertion: [pose, ranges, drift-prone travel], oldest first
        self._drift_m = 0.0                # drift-prone travel so far (rebased by each back-propagation)
        self._cell_drift = None            # per cell: least drift-prone travel of the insertions hitting it
        # Odometry heading-drift calibration (agents/odomcal.py): the prediction leaves out the drift per
        # metre that the fully matched steps measured.
        self.heading_drift = HeadingDrift() if odom_calibration else None
        self._matched_last = False     # the previous scan was fully matched (a calibration step's start)
        # Creep test (docs/slam.md, session 8; off at 0): the jump support test judges the correction
        # against the pose dead-reckoned from the estimate creep_window scans back, not only against this
        # scan's prediction. A robot entering a room can otherwise slide 3 cm off in steps of 1 to 1.2 cm,
        # each below jump_min_m, right after the same correction in one step was refused.
        self.creep_window = int(creep_window)
        # Facing test (docs/slam.md, session 8; off): the sub-cell finish pairs a point only with a face on
        # the side its beam comes from (scanmatch.surfel_model, free=...).
        self.facing = bool(facing)
        # Teammate fixes (agents/matefix.py, docs/slam.md sessions 8 and 9): the robot, which hears the
        # beacons, corrects the estimate along a degenerate match's weak direction with a teammate seen in
        # the scan (``fix_along_weak``). The tracker only carries the flag (the robot's tracker has it on,
        # agents.robot.new_tracker); the fixes are the robot's.
        self.mate_fix = bool(mate_fix)
        self._recent: deque = deque(maxlen=max(self.creep_window, 1))  # (estimate, step into it), oldest first
        self.map_changes = 0           # insertions plus re-renders: the map the robot sends changed
        self.clear_radius = 0.0        # the robot's footprint, cleared at every node on a re-render

    # ------------------------------------------------------------------ state
    @property
    def pose(self) -> tuple[float, float, float]:
        return self._pose if self._pose is not None else (0.0, 0.0, 0.0)

    @property
    def stats(self) -> dict:
        """Gate outcome counts (``accepted``, ``partial``, and one key per rejection reason), insertions,
        and the mean and median of each timing in ms."""
        out: dict = dict(self._counts)
        out["inserts"] = self.inserts
        for k, v in self._times.items():
            if v:
                out[k.replace("_ms", "_mean_ms")] = float(np.mean(v))
                out[k.replace("_ms", "_median_ms")] = float(np.median(v))
        return out

    @property
    def times(self) -> dict[str, list[float]]:
        """Raw per-call timings in ms (match_ms only for calls that ran the matcher)."""
        return self._times

    def invalidate(self) -> None:
        """Drop the cached field; call after changing ``grid`` from outside the tracker."""
        self._field = None

    # ------------------------------------------------------------------ update
    def update(self, odom_pose, ranges) -> tuple[float, float, float]:
        """Predict from the odometry increment, match the scan, apply the gate, maybe insert the scan."""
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
        slip = self._implausible(step)
        odom_turn = step[2]
        if self.heading_drift is not None:
            step = self.heading_drift.correct(step)
        if slip:
            # A wheel slip: the wheels report motion the body did not make. The matcher corrects it where
            # the scene constrains the pose, but in a corridor nothing would, so predict the body's
            # translation from its previous increment instead and keep only the odometry rotation (the
            # heading is constrained even in a corridor).
            lx, ly, _ = self._last_step
            step = (lx, ly, step[2])
            self._count("slip_suspected")
            if self.fuse:
                self._cov += self.slip_sigma_m ** 2 * np.eye(2)
        self._last_step = step
        dist = math.hypot(step[0], step[1])
        if self.fuse:
            self._cov += ((self.odom_sigma_frac * dist) ** 2 + 1e-8) * np.eye(2)
        self._unconstrained_m += dist
        prior = compose(self._pose, step)
        pose = prior
        low_score = False
        hold = False
        matched, weak = False, None  # for the pose graph: a full match, or the weak direction of a partial
        # A correction the map does not support (scanmatch.jump_support): the estimate keeps the prior
        # along it, and the scan waits, as after a low score, so that a wrong jump is not drawn into the map.
        refused = False
        applied = False  # the match set the estimate (accepted, or a degenerate match's constrained pose)
        supported = False  # the jump support test passed a correction
        pts, _ = scanmatch.scan_points(ranges, self._inc(ranges), self.range_min, self.range_max)
        levels, meta, occ = self._field_for(prior)
        if occ < self.min_map_cells:
            self._count("no_map")
        else:
            t0, c0 = time.perf_counter(), time.process_time()
            res = scanmatch.match(levels, meta, pts, prior, self.search_xy, self.search_th, self.params,
                                  surfels=self._field[4], anchor=self._creep_anchor(step))
            self._times["match_ms"].append((time.perf_counter() - t0) * 1e3)
            # CPU time as well: on a shared machine wall time also counts other processes' turns.
            self._times["match_cpu_ms"].append((time.process_time() - c0) * 1e3)
            self.last_result = res
            self.last_fusion = []
            refused = res.jump_refused and (res.accepted or (res.reason == "degenerate" and self.use_partial))
            supported = math.isfinite(res.support) and not res.jump_refused
            if res.accepted:
                pose = res.pose
                self._count("accepted")
                matched = applied = True
                self._unconstrained_m = 0.0
                if self.fuse:
                    self._cov = self._matched_cov(res)
            elif res.reason == "degenerate" and self.use_partial:
                pose = res.constrained_pose
                applied = True
                self._count("partial")
                # The one weak translation (unit, world frame), or None when both are weak.
                dirs = [v for v in np.asarray(res.free_dirs[:2].T, dtype=np.float64) if np.linalg.norm(v) > 0.5]
                self._weak_dir = weak = dirs[0] / np.linalg.norm(dirs[0]) if len(dirs) == 1 else None
                if self.fuse:
                    pose = self._fuse(res, pts, pose)
                hold = (self.hold_after_m > 0.0 and res.score >= self.hold_min_score
                        and self._unconstrained_m > self.hold_after_m)
            else:
                self._count(res.reason)
                low_score = res.reason == "low_score"
        if refused:
            self._count("jump_refused")
        elif supported:
            # A supported correction: later scans are judged from the estimate it gave.
            self._recent.clear()
        if self.heading_drift is not None:
            if matched and not refused and not slip and self._matched_last:
                self.heading_drift.add(dist, odom_turn, pose[2] - self._pose[2])
            self._matched_last = matched and not refused
        if self.backprop:
            self._drift_m += dist * (self.backprop_ok_rate if matched else 1.0)
            if applied and not refused:
                self._maybe_backpropagate(prior, pose, pts)
        if self.loop_closure:
            self._chain_step(step, dist, matched, weak, prior, pose)
        res = self.last_result
        known = (self.known_skip > 0.0 and (matched or weak is not None or hold)
                 and res.inliers >= self.known_skip * max(res.n_points, 1))
        self._pose = (pose[0], pose[1], wrap_angle(pose[2]))
        self._weak_now = weak
        if self.creep_window:
            self._recent.append((self._pose, step))
        if self._moved_enough():
            # A low score may mean the prediction is off (a slip beyond the window): inserting then would
            # draw a displaced copy of the walls. After a few such scans the robot is most likely in new
            # space the map does not cover yet, so it maps anyway rather than stay blind.
            if (low_score or refused) and self._skipped < self.max_skipped_inserts:
                self._skipped += 1
            elif hold:
                self._count("held")
            elif known:
                self._count("known_skipped")
            else:
                self._insert(ranges)
        self._times["update_ms"].append((time.perf_counter() - t_start) * 1e3)
        return self._pose

    # ------------------------------------------------------------------ helpers
    def _matched_cov(self, res) -> np.ndarray:
        """Translation covariance after an accepted match: the match's own, kept above a 5 mm floor (the
        point residuals are not independent, so the formal covariance is optimistic)."""
        cov = np.asarray(res.covariance, dtype=np.float64)[:2, :2]
        if not np.all(np.isfinite(cov)):
            return self._cov
        return cov + 0.005 ** 2 * np.eye(2)

    def _fuse(self, res, pts, pose):
        """The weak direction of a degenerate match: Kalman update of the odometry position along it
        (``scanmatch.fuse_weak``); the strong direction comes from the match, so its variance resets."""
        if self._weak_dir is None or self._field[4] is None:
            # Two free translations: nothing constrains the position, the match only set the heading.
            return pose
        d = self._weak_dir
        p_d = float(d @ self._cov @ d)
        pose, fz = scanmatch.fuse_weak(self._field[4], pts, pose, d, p_d)
        self.last_fusion = [fz]
        self._count("weak_fused" if fz.used else ("weak_outlier" if fz.outlier else "weak_none"))
        strong = np.array([-d[1], d[0]])
        self._cov = fz.post_var * np.outer(d, d) + 0.005 ** 2 * np.outer(strong, strong)
        return pose

    def _inc(self, ranges) -> float:
        return self.angle_increment if self.angle_increment is not None else 2.0 * math.pi / max(1, ranges.size)

    def _count(self, key: str) -> None:
        self._counts[key] = self._counts.get(key, 0) + 1

    def _implausible(self, step) -> bool:
        """Odometry increment a differential drive cannot make in one scan period: too long, sideways
        (the body cannot move sideways; curvature within one period accounts for |dx * dtheta| / 2),
        or a sudden change from the previous increment."""
        dx, dy, dth = step
        lx = self._last_step[0]
        return (math.hypot(dx, dy) > self.max_step_m
                or abs(dy) > self.max_lateral_m + 0.5 * abs(dx * dth)
                or abs(dx - lx) > self.max_jump_m)

    @property
    def weak_direction(self):
        """The unit weak direction (this frame) of the last scan's match when it was degenerate with one
        weak translation, else None."""
        return self._weak_now

    @property
    def unconstrained_m(self) -> float:
        """Travel since the last fully constrained match: how far the estimate may have drifted."""
        return self._unconstrained_m

    def fix_along_weak(self, pose, gain: float) -> None:
        """Take a position fix from outside (``agents.matefix.fix_tracked`` or ``fix_along``): the estimate
        moves to ``pose`` and the unconstrained travel shrinks as the fix's variance did."""
        self._pose = (float(pose[0]), float(pose[1]), wrap_angle(float(pose[2])))
        self._unconstrained_m *= max(0.0, 1.0 - float(gain))
        self._count("mate_fixes")

    def _creep_anchor(self, step):
        """The pose dead-reckoned to this scan from the estimate ``creep_window`` scans back (None when the
        creep test is off or the window is not full): what the jump support test measures from."""
        if not self.creep_window or len(self._recent) < self.creep_window:
            return None
        pose = self._recent[0][0]
        for _, s in list(self._recent)[1:]:
            pose = compose(pose, s)
        return compose(pose, step)

    def _moved_enough(self) -> bool:
        d = relative(self._last_insert, self._pose)
        return math.hypot(d[0], d[1]) >= self.insert_dist or abs(d[2]) >= self.insert_angle

    def _insert(self, ranges) -> None:
        t0 = time.perf_counter()
        self._draw(self._pose, ranges)
        self._times["insert_ms"].append((time.perf_counter() - t0) * 1e3)
        self._last_insert = self._pose
        self._skipped = 0
        self.inserts += 1
        self.map_changes += 1
        self._field = None
        if self.backprop:
            self._excursion.append([self._pose, ranges, self._drift_m])
        if self.loop_closure:
            self._add_node(ranges)

    # ------------------------------------------------------------------ pose graph
    def _add_node(self, ranges) -> None:
        """Chain edge to the previous node, then maybe a loop edge and an optimisation."""
        g = self.graph
        c = g.add_node(self._pose)
        self._scans.append(np.asarray(ranges, dtype=np.float32).copy())
        snap = self._snapped
        lp = self.loop
        if c > 0:
            prev = g.poses[c - 1]
            du = self._edge_du
            sig = lp.chain_sigma_m + lp.odom_sigma_m * math.sqrt(max(du, 0.0))
            if snap:
                # The snap is not a motion: the chain takes the predictions since the last node, as loose
                # as odometry over that travel, and the loop edge (below) carries the correction.
                z = relative(self._dead_at_node, self._dead)
                info = edge_information(sig, sig, math.radians(lp.chain_sigma_deg + 1.0))
            else:
                z = relative(prev, self._pose)
                d = self._edge_weak
                if du <= 1e-3:
                    info = edge_information(lp.chain_sigma_m, lp.chain_sigma_m, math.radians(lp.chain_sigma_deg))
                elif d is None:
                    info = edge_information(sig, sig, math.radians(lp.chain_sigma_deg))
                else:
                    # Loose only along the weak direction of the degenerate matches (a corridor).
                    cp, sp = math.cos(prev[2]), math.sin(prev[2])
                    local = (cp * d[0] + sp * d[1], -sp * d[0] + cp * d[1])
                    info = edge_information(sig, lp.chain_sigma_m, math.radians(lp.chain_sigma_deg), local)
            g.add_edge(c - 1, c, z, info)
        self._edge_du = 0.0
        self._edge_weak = None
        self._dead_at_node = self._dead
        snap_m, self._snapped, self._snap_m = self._snap_m, False, 0.0
        if snap or (lp.every > 0 and c % lp.every == 0):
            self._try_loop(c, check=snap, snap_m=snap_m)

    def _chain_step(self, step, dist: float, matched: bool, weak_dir, prior, pose) -> None:
        """Pose-graph bookkeeping of one scan: the dead-reckoned predictions, how loose the chain edge
        to the next node is, and snaps."""
        self._dead = compose(self._dead, step)
        if not matched:
            self._loose_step(dist, weak_dir)
        moved = math.hypot(pose[0] - prior[0], pose[1] - prior[1])
        if moved > self.loop.snap_m:
            # The match moved the estimate much farther than one scan's odometry error: it snapped onto
            # a part of the map that disagrees with where the drift had put the robot.
            self._snapped = True
            self._snap_m = max(self._snap_m, moved)

    def _loose_step(self, dist: float, weak_dir) -> None:
        """A step the match did not fully constrain: the chain edge to the next node loosens."""
        if self._edge_du > 0.0 and (weak_dir is None or self._edge_weak is None
                                    or abs(float(np.dot(weak_dir, self._edge_weak))) < 0.9):
            self._edge_weak = None
        elif self._edge_du == 0.0:
            self._edge_weak = weak_dir
        self._edge_du += dist

    def _tracker_for_submap(self, grid):
        return PoseTracker(grid, range_max=self.range_max, range_min=self.range_min,
                           angle_increment=self.angle_increment, sigma_m=self.sigma_m,
                           side_aware=self.side_aware, face_reach=self.face_reach, params=self.params,
                           subcell=self.subcell,
                           loop_closure=False)

    def _try_loop(self, c: int, check: bool = False, snap_m: float = 0.0) -> None:
        """Match node ``c`` against a submap of old nodes; a match is a loop edge. After a snap
        (``check``) it must agree with the snapped estimate, which the online matcher found against
        the whole map: two matchers on different maps agreeing is the consistency test. An
        optimisation that then moves some node much farther than the snap itself, or turns it by more
        than ``loop.max_turn_deg``, bent the chain around a wrong edge: it is undone."""
        g = self.graph
        nodes = loopclosure.submap_nodes(g.poses, c, self.loop)
        if not nodes:
            return
        found = loopclosure.match_submap(g.poses, self._scans, nodes, c, self._tracker_for_submap, self.loop)
        if found is None:
            return
        measured, _ = found
        if check:
            d = relative(self._pose, measured)
            if math.hypot(d[0], d[1]) > self.loop.agree_m or abs(d[2]) > math.radians(self.loop.agree_deg):
                self._count("loop_disagreed")
                return
        a = nodes[0]
        g.add_edge(a, c, relative(g.poses[a], measured),
                   edge_information(self.loop.loop_sigma_m, self.loop.loop_sigma_m,
                                    math.radians(self.loop.loop_sigma_deg)), loop=True)
        before = np.array(g.poses)
        g.optimize()
        after = np.array(g.poses)
        moved = float(np.hypot(*(after[:, :2] - before[:, :2]).T).max())
        turned = float(np.abs(np.arctan2(np.sin(after[:, 2] - before[:, 2]), np.cos(after[:, 2] - before[:, 2]))).max())
        if check and (moved > max(self.loop.max_move_per_snap * snap_m, self.loop.agree_m)
                      or turned > math.radians(self.loop.max_turn_deg)):
            g.poses = [tuple(p) for p in before]
            g.edges.pop()
            self._count("loop_inconsistent")
            return
        self._count("loop_edges")
        if moved > self.loop.rerender_m:
            self._rerender()

    def _rerender(self) -> None:
        """The map again from every node's scan at its optimised pose; the estimate follows the newest."""
        t0 = time.perf_counter()
        self._redraw((pose, ranges, None) for pose, ranges in zip(self.graph.poses, self._scans))
        self._pose = self.graph.poses[-1]
        self._last_insert = self._pose
        self._count("rerenders")
        self._times.setdefault("rerender_ms", []).append((time.perf_counter() - t0) * 1e3)

    def _redraw(self, entries) -> None:
        """The map from scratch: ``(pose, ranges, drift-prone travel or None)`` per insertion, in order,
        each with the robot's footprint cleared."""
        self.grid.logodds[...] = 0.0
        self.match_grid.logodds[...] = 0.0  # the same array without match_freeze
        if self._hits is not None:
            self._hits[...] = 0.0
        if self._cell_drift is not None:
            self._cell_drift[...] = np.inf
        for pose, ranges, drift in entries:
            self._draw(pose, ranges, drift)
            if self.clear_radius > 0.0:
                self.grid.clear_disc(pose[0], pose[1], self.clear_radius)
        self._field = None
        self.map_changes += 1

    def _draw(self, pose, ranges, drift: float | None = None) -> None:
        """One scan at ``pose`` into the robot's map, the matcher's own grid (``match_freeze``) and the
        sub-cell means. ``drift``: the drift-prone travel to note on its cells (``backprop``; default the
        current one)."""
        for g in (self.grid,) if self.match_grid is self.grid else (self.grid, self.match_grid):
            g.update(pose, ranges, self._inc(ranges), range_max=self.range_max, range_min=self.range_min)
        if self.subcell or self.backprop:
            self._add_hits(ranges, pose, drift)

    def _add_hits(self, ranges, pose, drift: float | None = None) -> None:
        """Accumulate the end points of the scan's hits (the cells ``grid.update`` marks) per cell, and
        note on each the least drift-prone travel of the insertions that hit it (``backprop``)."""
        g = self.match_grid
        n = g.size
        if self._hits is None and self.subcell:
            self._hits = np.zeros((3, n, n), dtype=np.float32)
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(ranges) & (ranges > self.range_min) & (ranges <= self.range_max)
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
        if self.backprop:
            if self._cell_drift is None:
                self._cell_drift = np.full((n, n), np.inf, dtype=np.float32)
            np.minimum.at(self._cell_drift, (rr, c), np.float32(self._drift_m if drift is None else drift))
        if self._hits is None:
            return
        if self.hits_cap > 0:
            keep = self._hits[2][rr, c] < self.hits_cap
            c, rr, ex, ey = c[keep], rr[keep], ex[keep], ey[keep]
        np.add.at(self._hits[0], (rr, c), ex - (c + 0.5) * res)
        np.add.at(self._hits[1], (rr, c), ey - (rr + 0.5) * res)
        np.add.at(self._hits[2], (rr, c), 1.0)

    # ------------------------------------------------------------------ snap back-propagation
    def _reference_drift(self, pose, pts) -> float:
        """Median drift-prone travel noted on the cells that the scan's points at ``pose`` fall on (inf
        when none of them falls on a hit cell)."""
        if self._cell_drift is None or len(pts) == 0:
            return math.inf
        g = self.match_grid
        c, s = math.cos(pose[2]), math.sin(pose[2])
        wx = pose[0] + c * pts[:, 0] - s * pts[:, 1]
        wy = pose[1] + s * pts[:, 0] + c * pts[:, 1]
        col = np.floor((wx - g.meta.origin_x) / g.resolution).astype(np.int64)
        row = np.floor((wy - g.meta.origin_y) / g.resolution).astype(np.int64)
        ok = (col >= 0) & (col < g.size) & (row >= 0) & (row < g.size)
        v = self._cell_drift[row[ok], col[ok]]
        v = v[np.isfinite(v)]
        return float(np.median(v)) if v.size >= 10 else math.inf

    def _maybe_backpropagate(self, prior, pose, pts) -> None:
        """A correction onto content drawn long (in drift-prone travel) ago: redraw what came after it."""
        d = (pose[0] - prior[0], pose[1] - prior[1], wrap_angle(pose[2] - prior[2]))
        if math.hypot(d[0], d[1]) < self.backprop_min_m:
            return
        ref = self._reference_drift(pose, pts)
        span = self._drift_m - ref
        if not span >= self.backprop_min_drift_m:
            return
        t0 = time.perf_counter()
        moved = 0
        for item in self._excursion:
            old, _, drift = item
            if drift <= ref:
                continue
            w = min(1.0, (drift - ref) / span)
            item[0] = (old[0] + w * d[0], old[1] + w * d[1], wrap_angle(old[2] + w * d[2]))
            item[2] = ref
            moved += 1
        self._drift_m = ref
        if moved:
            # The whole map again: taking scans back from a clamped grid would leave the saturated walls
            # where they were, and the moved scans would only add a second copy.
            self._redraw(self._excursion)
            self._count("backprops")
            self._times.setdefault("backprop_ms", []).append((time.perf_counter() - t0) * 1e3)

    def _field_for(self, prior):
        """Likelihood pyramid of the map window around ``prior`` (cached between insertions)."""
        f = self._field
        if f is not None and math.hypot(prior[0] - f[2][0], prior[1] - f[2][1]) <= self._recentre_m:
            return f[0], f[1], f[3]
        t0 = time.perf_counter()
        g = self.match_grid
        res = g.resolution
        n = g.size
        half = int(math.ceil(self._half_m / res))
        r, c = g.cell_of(prior[0], prior[1])
        r0, r1 = max(0, r - half), min(n, r + half + 1)
        c0, c1 = max(0, c - half), min(n, c + half + 1)
        lo = g.logodds[r0:r1, c0:c1]
        occ = int(np.count_nonzero(lo >= g.occ_threshold))
        if self.side_aware:
            masks = scanmatch.face_masks(lo, g.occ_threshold, g.free_threshold, reach=self.face_reach)
            field0 = scanmatch.directional_fields(lo, res, self.sigma_m, faces=masks)
        else:
            masks = (lo >= g.occ_threshold)[None]
            field0 = scanmatch.likelihood_field(lo, res, self.sigma_m, g.occ_threshold)
        levels = scanmatch.build_pyramid(field0, self.params.n_levels)
        meta = GridMeta(res, g.meta.origin_x + c0 * res, g.meta.origin_y + r0 * res)
        surfels = None
        if self.subcell and self._hits is not None:
            hx, hy, hn = self._hits[:, r0:r1, c0:c1]
            cnt = np.maximum(hn, 1.0)
            surfels = scanmatch.surfel_model(masks, hx / cnt, hy / cnt, meta, corner_lines=self.params.corner_lines,
                                             free=(lo <= g.free_threshold) if self.facing else None)
        self._field = (levels, meta, (prior[0], prior[1]), occ, surfels)
        self._times["field_ms"].append((time.perf_counter() - t0) * 1e3)
        return levels, meta, occ
