"""Map merging without known start poses (``merge: features``): transforms estimated from the maps alone.

As in multirobot_map_merge, each pair of maps is matched with image features (ORB, 2-NN both ways with
a ratio test) and ``cv2.estimateAffinePartial2D`` with RANSAC; transforms are chained over a spanning
tree of accepted pairs and refined (each map re-aligned on the others' walls). Unlike it:

- keypoints are converted to metres in their map's own frame (resolution and origin) before any
  estimation, so every transform is in metres and radians and maps of different resolutions match;
- the similarity from RANSAC must have scale 1 within ``SCALE_TOL`` and is made rigid;
- small maps give ORB too few repeatable corners, so a correlative search (the rotations that line up
  the two maps' wall orientations, FFT over every translation) adds its best distinct peaks as
  hypotheses of their own;
- each hypothesis is refined on occupied cells (Gauss-Newton on the other map's distance field, which
  slides along a corridor where point-to-point ICP creeps; one whose walls barely meet after the widest
  gate goes no further) and then verified geometrically: walls of one map must land on walls of the
  other, not in its free space. A pair with two distinct hypotheses that both pass (self-similar
  rooms) is rejected as ambiguous rather than guessed;
- a map connected to the anchor by no accepted pair is left out, never placed by a guess;
- pairs are matched only while they join two groups of maps not yet connected (n - 1 accepted pairs
  place n maps, against n (n - 1) / 2 matched before), the tree built in matching order: priors first,
  then pairs whose ORB hypotheses alone verify, then the rest; a pair that joins two groups must agree
  with every map of both where they overlap (a crop of one office fits an identical one down the
  corridor);
- incremental: features, pair results and whole results are cached by map content (MergeCache), so a
  re-merge matches only new or changed maps, and a pair whose prior still verifies skips the search.

A transform ``(x, y, theta)`` maps a robot frame to the common frame, ``p_common = R(theta) p + (x, y)``
(docs/architecture.md "Conventions"); the common frame is the anchor robot's frame.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy import fft as scipy_fft

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta
from mapcore.poses import compose, invert, wrap_angle
from mapcore.registration import DistanceField, align_many, align_to_field, kabsch, transform_points

from central.mergecache import LRU, map_key

__all__ = ["MergeCache", "PairMatch", "estimate_pair", "estimate_transforms"]

# Feature matching (map_merge uses ratio 0.7, >= 6 matches, RANSAC 3 px / 2000 iterations / 0.99).
RATIO = 0.75
MIN_MATCHES = 6
RANSAC_THRESH_CELLS = 3.0
RANSAC_ITERS = 5000
SCALE_TOL = 0.05
MAX_HYPOTHESES = 3            # sequential RANSAC: the runners-up expose self-similar structure
# map_merge's confidence inliers / (8 + 0.3 matches); it accepts >= 1.0. Ours is only a first gate: the
# geometric verification below is what accepts a pair, so it can be lower.
MIN_CONFIDENCE = 0.3
MIN_INLIERS = 5
# Verification, distances in cells of the coarser map.
AGREE_TOL_CELLS = 2.0
PRECHECK_AGREEMENT = 0.3      # at the RANSAC pose, before ICP
# After the widest ICP gate. Far below what the gate and a rival need (MIN_AGREEMENT, and
# RIVAL_AGREEMENT_GAP under it): in the bench's 30-map merges (office seeds 1 to 3, house seed 1) every
# hypothesis that ended at 0.75 or more had 0.71 or more here.
PROMISING_AGREEMENT = 0.6
MIN_AGREEMENT = 0.8           # fraction of occupied cells in the overlap matched by the other map
MAX_CONFLICT = 0.05           # fraction of them lying in the other map's free space, away from walls
# Longest side of one connected patch of conflict: noise scatters, and a teammate seen in one map (a
# 0.4 m robot, not masked while unplaced) is an arc no longer than its diameter; a wall of a wrong merge
# laid across a room is longer.
MAX_CONFLICT_BLOB_M = 0.55
# A hypothesis that fails the gate but fits about as well as the one that passes still makes the pair
# ambiguous: a true placement that fails only on a bit of map noise must not leave a wrong one as the
# "only" fit. About as well: agreement within RIVAL_AGREEMENT_GAP and conflict within RIVAL_CONFLICT_RATIO
# times (plus RIVAL_CONFLICT_SLACK) of the passing one's, with at least half the overlap the gate asks for.
RIVAL_AGREEMENT_GAP = 0.05
RIVAL_CONFLICT_RATIO = 1.5
RIVAL_CONFLICT_SLACK = 0.01
# Enough shared room that a near-symmetric building (tb3_sandbox's halves) cannot fit by chance; a map
# short of it waits until it grows.
MIN_OVERLAP_M2 = 10.0
MIN_OVERLAP_WALL_M = 7.5      # occupied cells of either map in the overlap, as metres of wall
# Two hypotheses closer than this are the same one.
SAME_T_M = 0.3
SAME_TH_RAD = math.radians(5.0)
# Final joint refinement may only nudge a verified placement.
MAX_REFINE_T_M = 0.25
MAX_REFINE_TH_RAD = math.radians(3.0)
ICP_GATES = (4.0, 2.0, 1.5)   # shrinking distance gates, in cells of the coarser map
ICP_MAX_POINTS = 1500         # per hypothesis; the final joint refinement uses more
ICP_FINAL_POINTS = 6000
# The final refinement aligns the walls near each robot's start: the transform is the start pose, and a
# SLAM map is most accurate around where it began (drift grows with the path). Fewer walls than this
# there that the other maps also have: all of them.
START_AREA_M = 4.0
START_AREA_MIN_CELLS = 300
JOINT_ROUNDS = 1
JOINT_GATES = (2.0, 1.5)
# The others' walls are rasterised this many times finer than the map's cells for the joint refinement:
# a wall snapped to the lattice moves by up to half a lattice cell, all of it the same way.
JOINT_FIELD_SUBCELLS = 2
# Two groups of maps joined by a pair disagree where a map of one lays a wall this long across the
# other's free space (twice the pair gate's patch: the maps in between were not matched directly).
CONSISTENT_BLOB_M = 2.0 * MAX_CONFLICT_BLOB_M
JOINT_BOX_MARGIN_M = 1.0      # others whose walls' box is farther than this from a map's cannot pull it
# Correlative hypotheses (small maps give ORB too few repeatable corners): every rotation, FFT over
# translations, on a coarse likelihood field of a's walls minus a penalty for b's walls in a's rooms.
CORR_RES_M = 0.1
CORR_STEP_RAD = math.radians(2.0)
CORR_SIGMA_M = 0.1
CORR_FREE_PENALTY = 0.5
CORR_PEAKS = 24               # distinct peaks kept as hypotheses (the runners-up expose symmetry)
CORR_DISTINCT_M = 0.5
CORR_DISTINCT_RAD = math.radians(10.0)
CORR_MIN_SCORE = 0.25        # mean field value of b's walls at the peak
# Rotations the correlative search tries: only those that line up the two maps' wall orientations, the
# peaks of the circular correlation of their orientation histograms (2 degree bins over 180 degrees,
# each peak also at +180 degrees and with SPEC_SPREAD bins either side: within 1 degree of the truth on
# 48 random crops of 4 buildings, as the full sweep); every rotation if a map has
# too few walls for a histogram.
SPEC_BINS = 90
SPEC_PEAKS = 4                # at most this many peaks (a Manhattan building has 2: 0 and 90 degrees)
SPEC_PEAK_FRAC = 0.4          # of the best peak's correlation
SPEC_SPREAD = 2
CLIMB_RUN = 2 * SPEC_SPREAD + 1  # grid steps a climb covers: one orientation peak's spread
FA_SIZES = 4                  # FFTs of a map's field kept, one per FFT size (memory: ~1 MB each)
ORB_FEATURES = 3000
ORB_PATCH = 31
ORB_LEVELS = 6


@dataclass(frozen=True)
class PairMatch:
    """An accepted match: ``T`` = (x, y, theta) maps b's frame into a's frame (metres, radians)."""

    T: tuple
    confidence: float
    inliers: int
    agreement: float
    overlap_cells: int
    conflict: float = 0.0
    matches: int = 0


# ---------------------------------------------------------------------------------------------- poses

def _close(a, b, dt=SAME_T_M, dth=SAME_TH_RAD):
    return math.hypot(a[0] - b[0], a[1] - b[1]) <= dt and abs(wrap_angle(a[2] - b[2])) <= dth


# ------------------------------------------------------------------------------------- per-map features

def _resample(grid, meta, res):
    """The grid at resolution ``res`` on the same origin. Finer: each cell takes the cell under its
    centre. Coarser: occupied if any occupied cell centre falls in it, else free if any free one does,
    so thin walls survive."""
    if abs(res - meta.resolution) < 1e-12:
        return grid, meta
    h, w = grid.shape
    f = meta.resolution / res
    oh, ow = int(math.ceil(h * f)), int(math.ceil(w * f))
    if res < meta.resolution:
        rows = np.minimum(((np.arange(oh) + 0.5) / f).astype(np.int64), h - 1)
        cols = np.minimum(((np.arange(ow) + 0.5) / f).astype(np.int64), w - 1)
        return grid[np.ix_(rows, cols)], GridMeta(res, meta.origin_x, meta.origin_y)
    rr, cc = np.nonzero(grid != UNKNOWN)
    orow = np.minimum(((rr + 0.5) * f).astype(np.int64), oh - 1)
    ocol = np.minimum(((cc + 0.5) * f).astype(np.int64), ow - 1)
    occ = grid[rr, cc] != FREE
    out = np.full((oh, ow), UNKNOWN, np.int8)
    out[orow[~occ], ocol[~occ]] = FREE
    out[orow[occ], ocol[occ]] = OCCUPIED
    return out, GridMeta(res, meta.origin_x, meta.origin_y)


def _render(grid):
    """8-bit image for the detector: occupied dark on light. Unknown is rendered as free, because the
    unknown edge of a robot map is where it stopped looking (lidar range, crop), not structure."""
    img = np.full(grid.shape, 255, np.uint8)
    img[(grid != FREE) & (grid != UNKNOWN)] = 0
    # Walls thickened to 3 cells and blurred: one-cell walls, and the staircase a rotated wall gets on
    # the grid, give BRIEF tests that do not repeat from map to map.
    img = cv2.erode(img, np.ones((3, 3), np.uint8))
    return cv2.GaussianBlur(img, (0, 0), 1.5)


_DETECTOR = None


def _detector():
    global _DETECTOR
    if _DETECTOR is None:
        # AKAZE, map_merge's default, is not in OpenCV 5's main modules; ORB is. A low FAST threshold,
        # since the blurred walls have soft corners.
        _DETECTOR = cv2.ORB_create(nfeatures=ORB_FEATURES, scaleFactor=1.2, nlevels=ORB_LEVELS,
                                   edgeThreshold=ORB_PATCH, patchSize=ORB_PATCH, fastThreshold=5)
    return _DETECTOR


class _MapData:
    """A map with its keypoints in metres (own frame) and its occupied cells, for matching."""

    def __init__(self, grid, meta, work_res):
        # A copy: the features are cached by content and computed lazily, so the caller's array may not
        # change under them.
        grid = np.array(grid, copy=True)
        self.grid, self.meta = grid, meta
        self.work_res = work_res
        self._kp = self._desc = None
        self._spectrum = None
        self._fa = {}
        occ = (grid != FREE) & (grid != UNKNOWN)
        rr, cc = np.nonzero(occ)
        self.occ = np.column_stack((meta.origin_x + (cc + 0.5) * meta.resolution,
                                    meta.origin_y + (rr + 0.5) * meta.resolution))
        self._field = False
        # Cell classes: 0 unknown, 1 free, 2 occupied; distance (cells) to the nearest occupied cell.
        self.cls = np.zeros(grid.shape, np.uint8)
        self.cls[grid == FREE] = 1
        self.cls[occ] = 2
        self.dist = cv2.distanceTransform((~occ).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        self._codes = {}
        self._coarse = None
        self._coarse_grid = None

    def code(self, tol, shift=0):
        """Cell class plus 4 where a wall is within ``tol`` cells (``_verify``'s one image per map: a
        uint8 warp and a histogram instead of a float warp and a dozen whole-grid masks), shifted left
        by ``shift`` bits (a's half of ``_verify``'s byte: kept, not shifted again at every call)."""
        c = self._codes.get((tol, shift))
        if c is None:
            c = (self.cls + np.uint8(4) * (self.dist <= tol).view(np.uint8) if shift == 0
                 else self.code(tol) << shift)
            self._codes[(tol, shift)] = c
        return c

    @property
    def field(self):
        """Distance to this map's walls (mapcore.registration.DistanceField), what pair ICP aligns to."""
        if self._field is False:
            self._field = (DistanceField(self.cls == 2, self.meta.resolution, (self.meta.origin_x, self.meta.origin_y))
                           if len(self.occ) else None)
        return self._field

    def _features(self):
        """ORB keypoints (metres, own frame) and descriptors, computed on first use: a pair whose prior
        still verifies, and a map already placed, never need them."""
        wg, wm = _resample(self.grid, self.meta, self.work_res)
        # Padded so that walls at the map's edge still get keypoints (ORB skips a border of a patch).
        img = cv2.copyMakeBorder(_render(wg), ORB_PATCH, ORB_PATCH, ORB_PATCH, ORB_PATCH,
                                 cv2.BORDER_CONSTANT, value=255)
        kps, desc = _detector().detectAndCompute(img, None)
        if kps:
            # (col, row) of the work grid, cell centres at integers
            uv = np.array([k.pt for k in kps], np.float64) - ORB_PATCH
            self._kp = np.column_stack((wm.origin_x + (uv[:, 0] + 0.5) * wm.resolution,
                                        wm.origin_y + (uv[:, 1] + 0.5) * wm.resolution))
            self._desc = desc
        else:
            self._kp, self._desc = np.zeros((0, 2)), False

    @property
    def kp(self):
        if self._kp is None:
            self._features()
        return self._kp

    @property
    def desc(self):
        if self._kp is None:
            self._features()
        return None if self._desc is False else self._desc

    def spectrum(self):
        """Wall orientation histogram (SPEC_BINS bins over [0, pi), zero mean, unit norm) of the coarse
        walls: gradient directions of the blurred wall mask, weighted by squared magnitude. Walls of b
        rotated by theta land on a's walls only where a's histogram is b's shifted by theta (mod pi),
        as in Carpin's Hough-spectrum map merging (2008)."""
        if self._spectrum is None:
            g, _ = self.coarse_grid()
            img = cv2.GaussianBlur((g == OCCUPIED).astype(np.float32), (0, 0), 1.5)
            gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3)
            gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3)
            w = gx * gx + gy * gy
            keep = w > 1e-6
            ang = np.mod(np.arctan2(gy[keep], gx[keep]), math.pi)
            h, _ = np.histogram(ang, bins=SPEC_BINS, range=(0.0, math.pi), weights=w[keep])
            # circular smoothing over one bin either side
            h = 0.25 * np.roll(h, 1) + 0.5 * h + 0.25 * np.roll(h, -1)
            h = h - h.mean()
            n = float(np.linalg.norm(h))
            self._spectrum = h / n if n > 0 else None
        return self._spectrum

    def coarse_grid(self):
        """(grid, meta) at CORR_RES_M (or the map's own resolution if coarser), for the wall spectrum
        and the correlative field alike."""
        if self._coarse_grid is None:
            self._coarse_grid = _resample(self.grid, self.meta, max(CORR_RES_M, self.meta.resolution))
        return self._coarse_grid

    def field_fft(self, shape):
        """rfft2 of the coarse field at the FFT size ``shape`` (the last FA_SIZES sizes kept)."""
        if shape not in self._fa:
            if len(self._fa) >= FA_SIZES:
                self._fa.pop(next(iter(self._fa)))
            self._fa[shape] = scipy_fft.rfft2(self.coarse()[0], shape)
        return self._fa[shape]

    def coarse(self):
        """(field, meta, wall points) at CORR_RES_M for the correlative search: the field is
        exp(-d^2 / 2 sigma^2) of the distance d to a wall, minus CORR_FREE_PENALTY on free cells more
        than two cells from any wall; the wall points are the coarse occupied cell centres (metres)."""
        if self._coarse is None:
            g, m = self.coarse_grid()
            occ = g == OCCUPIED
            d = cv2.distanceTransform((~occ).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * m.resolution
            field = np.exp(-(d * d) / (2.0 * CORR_SIGMA_M ** 2)).astype(np.float32)
            field[(g == FREE) & (d > 2.0 * m.resolution)] -= CORR_FREE_PENALTY
            rr, cc = np.nonzero(occ)
            pts = np.column_stack((m.origin_x + (cc + 0.5) * m.resolution, m.origin_y + (rr + 0.5) * m.resolution))
            self._coarse = (field, m, pts)
        return self._coarse


# ------------------------------------------------------------------------------------------- matching

def _ratio_matches(d1, d2):
    """For each descriptor of d1, whether its nearest in d2 passes the ratio test, and that nearest.
    cv2.batchDistance's two nearest (what BFMatcher.knnMatch runs), without a DMatch object a pair;
    which of two equally near is first does not matter: such a pair fails the test."""
    dist, idx = cv2.batchDistance(d1, d2, cv2.CV_32S, normType=cv2.NORM_HAMMING, K=2)
    return dist[:, 0] < RATIO * dist[:, 1], idx[:, 0]


def _match(a: _MapData, b: _MapData):
    """Index pairs (i in a, j in b) passing the ratio test in both directions and mutual, by i."""
    if a.desc is None or b.desc is None or len(a.kp) < 2 or len(b.kp) < 2:
        return np.zeros((0, 2), np.int64)
    ok_ab, j_of = _ratio_matches(a.desc, b.desc)
    i = np.flatnonzero(ok_ab)
    j = j_of[i]
    # Back from b only from the descriptors that a's matches reach (a row's nearest does not depend on
    # the other rows): a fraction of b's.
    js, inv = np.unique(j, return_inverse=True)
    ok_ba, i_of = _ratio_matches(b.desc[js], a.desc) if len(js) else (np.zeros(0, bool), np.zeros(0, np.int32))
    keep = ok_ba[inv] & (i_of[inv] == i)
    return np.column_stack((i[keep], j[keep])).astype(np.int64)


def _unit_scale(M):
    """Whether a 2x3 similarity has scale 1 within SCALE_TOL: both maps are in metres, so any other
    scale is a wrong match, not a unit mismatch to absorb."""
    return abs(math.hypot(M[0, 0], M[1, 0]) - 1.0) <= SCALE_TOL


def _warp_into(a: _MapData, b: _MapData, T_a_b, tol):
    """b's ``code(tol)`` (cell class, wall within ``tol`` of b's cells) sampled at a's cell centres
    (nearest), on the window of a's lattice that b's grid can cover: (codes, rows, cols), the window
    as slices of a's grid. Elsewhere b's code would be 0 (unknown), which counts for nothing."""
    ra, rb = a.meta.resolution, b.meta.resolution
    c, s = math.cos(T_a_b[2]), math.sin(T_a_b[2])
    # a cell (col, row) -> b cell coordinate with centres at integers: (R^T (p_a - t) - o_b) / rb - 0.5,
    # in plain floats (numpy's cost per call was most of this function's)
    k = ra / rb
    vx = a.meta.origin_x + 0.5 * ra - T_a_b[0]
    vy = a.meta.origin_y + 0.5 * ra - T_a_b[1]
    off = ((c * vx + s * vy - b.meta.origin_x) / rb - 0.5, (-s * vx + c * vy - b.meta.origin_y) / rb - 0.5)
    M = np.array([[c * k, s * k, off[0]], [-s * k, c * k, off[1]]])
    h, w = a.grid.shape
    # b's grid edges in a's cell coordinates, 2 cells wider for the nearest rounding.
    hb, wb = b.grid.shape
    k = rb / ra
    cols, rows = [], []
    for u, v in ((-0.5, -0.5), (wb - 0.5, -0.5), (-0.5, hb - 0.5), (wb - 0.5, hb - 0.5)):
        du, dv = u - off[0], v - off[1]
        cols.append(k * (c * du - s * dv))                 # A^-1 = R rb / ra
        rows.append(k * (s * du + c * dv))
    x0, x1 = max(0, math.floor(min(cols)) - 2), min(w, math.ceil(max(cols)) + 3)
    y0, y1 = max(0, math.floor(min(rows)) - 2), min(h, math.ceil(max(rows)) + 3)
    if x1 <= x0 or y1 <= y0:
        return np.zeros((0, 0), np.uint8), slice(0, 0), slice(0, 0)
    # Warped from a's cell (0, 0) as before, only not past the window: warpAffine's fixed-point source
    # coordinates of a cell depend on the cell and M alone, not on the output's size.
    flags = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
    out = cv2.warpAffine(b.code(tol), M, (x1, y1), flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return out[y0:, x0:], slice(y0, y1), slice(x0, x1)


def _verify_tables():
    """Per pair of codes (8 a's code + b's code, as ``_MapData.code``): weights of the overlap, the
    occupied cells in it, the matched ones and the conflicting ones, and whether the cell conflicts."""
    w = np.zeros((64, 4))
    bad = np.zeros(64, np.uint8)
    for ca, cb in itertools.product(range(8), repeat=2):
        ka, kb, na, nb = ca & 3, cb & 3, bool(ca & 4), bool(cb & 4)
        if ka == 0 or kb == 0 or ka == 3 or kb == 3:
            continue
        a_occ, b_occ = ka == 2, kb == 2
        a_bad = a_occ and kb == 1 and not nb               # a's wall in b's room, away from b's walls
        b_bad = b_occ and ka == 1 and not na
        w[8 * ca + cb] = (1, a_occ + b_occ, (a_occ and nb) + (b_occ and na), a_bad + b_bad)
        bad[8 * ca + cb] = a_bad or b_bad
    return w, bad


_VERIFY_W, _VERIFY_BAD = _verify_tables()


def _verify(a: _MapData, b: _MapData, T_a_b, blob_if=None):
    """(agreement, conflict, overlap cells, occupied cells in the overlap, longest conflict patch in m)
    of b placed in a by T_a_b.

    ``blob_if(agreement, conflict, overlap, n_occ)``: whether the caller will look at the patch; when
    it says no, the patch is reported as 0.0 without labelling the conflict cells (a connected
    components pass, the dearest step here, and needless for a placement that fails on the rest).

    Counted on a's lattice. Agreement: occupied cells of either map in the overlap with an occupied
    cell of the other within AGREE_TOL_CELLS. Conflict: those lying in the other map's free space
    farther than that from its walls (a wall of one map across a room of the other)."""
    coarse = max(a.meta.resolution, b.meta.resolution)
    bcode, rows, cols = _warp_into(a, b, T_a_b, AGREE_TOL_CELLS * coarse / b.meta.resolution)
    # Both maps' codes in one byte, counted at once; a's code is at most 6.
    pair = cv2.add(a.code(AGREE_TOL_CELLS * coarse / a.meta.resolution, 3)[rows, cols], bcode)
    hist = cv2.calcHist([pair], [0], None, [64], [0, 64]).ravel().astype(np.float64)
    overlap, n_occ, matched, conflict = np.rint(hist @ _VERIFY_W).astype(np.int64).tolist()
    if n_occ == 0:
        return 0.0, 1.0, overlap, 0, 0.0
    agreement, conflict = matched / n_occ, conflict / n_occ
    if conflict == 0 or (blob_if is not None and not blob_if(agreement, conflict, overlap, n_occ)):
        return agreement, conflict, overlap, n_occ, 0.0
    n, _, stats, _ = cv2.connectedComponentsWithStats(_VERIFY_BAD[pair], connectivity=8)
    # Longest side (m) of the largest conflict patch.
    blob = (float(np.maximum(stats[1:, cv2.CC_STAT_WIDTH], stats[1:, cv2.CC_STAT_HEIGHT]).max()) * a.meta.resolution
            if n > 1 else 0.0)
    return agreement, conflict, overlap, n_occ, blob


def _enough_overlap(a, overlap, n_occ, share=1.0):
    """At least ``share`` of the shared room and wall the gate asks for (counted on a's lattice)."""
    res = a.meta.resolution
    return overlap * res * res >= share * MIN_OVERLAP_M2 and n_occ * res >= share * MIN_OVERLAP_WALL_M


def _passes(a, agreement, conflict, overlap, n_occ, blob):
    return (agreement >= MIN_AGREEMENT and conflict <= MAX_CONFLICT and blob <= MAX_CONFLICT_BLOB_M
            and _enough_overlap(a, overlap, n_occ))


def _correlative(a: _MapData, b: _MapData):
    """Distinct T_a_b hypotheses ``[(T, score)]``, best first, from a correlative search.

    For each rotation tried (CORR_STEP_RAD apart, around the wall spectrum's peaks: ``_rotations``) b's
    coarse wall points are rasterised and cross-correlated with a's coarse field by FFT, which scores
    every translation at once (Olson 2009's correlative matching, on whole maps). The rotations around
    a peak are climbed from its middle (``_climb``), not all correlated. Peaks closer than
    CORR_DISTINCT_M / CORR_DISTINCT_RAD to a better one are the same hypothesis. Each is only a start:
    ``_estimate`` refines and verifies it like an ORB one.
    """
    fa, ma, _ = a.coarse()
    _, _, pb = b.coarse()
    if len(pb) < 10 or not np.any(fa > 0.5):
        return []
    res = ma.resolution
    ha, wa = fa.shape
    centre = pb.mean(0)
    q0x, q0y = pb[:, 0] - centre[0], pb[:, 1] - centre[1]
    n = float(len(pb))
    thr = (1.0 - 1e-6) * CORR_MIN_SCORE * n
    # A shift can reach thr only with at least k of b's points over a's grid, since the field is at most
    # 1 there (and 0 outside): half a point of slack for the FFT's rounding.
    k = max(1, int(math.ceil(thr - 0.5)))
    # b's walls in every rotation at once (rows of Q), each rasterised on its own extent (rfft pads it
    # with zeros to the FFT size); the cosines from math, as one rotation at a time would have them.
    ths = _rotations(a, b)
    C = np.array([[math.cos(th)] for th in ths])
    S = np.array([[math.sin(th)] for th in ths])
    QX, QY = C * q0x - S * q0y, S * q0x + C * q0y
    qxmin, qymin = QX.min(1), QY.min(1)
    UX = np.floor((QX - qxmin[:, None]) / res).astype(np.int64)
    UY = np.floor((QY - qymin[:, None]) / res).astype(np.int64)
    EH, EW = UY.max(1) + 1, UX.max(1) + 1
    start = np.concatenate(([0], np.cumsum(EH * EW)))
    counts = np.bincount((UY * EW[:, None] + UX + start[:-1, None]).ravel(), minlength=int(start[-1])).astype(np.float32)
    # The row shifts dr that put k points in a's rows: from minus the k-th highest raster row to ha - 1
    # minus the k-th lowest; likewise columns. The FFT only has to keep those free of wrapped overlap
    # (a shift dr and dr + sh must not both put points on a's rows), so it is ha plus about three
    # quarters of b's raster a side rather than ha plus all of it.
    m = UX.shape[1]
    RY = np.partition(UY, (k - 1, m - k), axis=1)
    RX = np.partition(UX, (k - 1, m - k), axis=1)
    rasters = []
    sh = sw = 0
    for r, th in enumerate(ths):
        eh, ew = int(EH[r]), int(EW[r])
        img = counts[start[r]:start[r + 1]].reshape(eh, ew)
        rows = (-int(RY[r, m - k]), ha - 1 - int(RY[r, k - 1]))
        cols = (-int(RX[r, m - k]), wa - 1 - int(RX[r, k - 1]))
        sh = max(sh, ha - rows[0], rows[1] + eh)
        sw = max(sw, wa - cols[0], cols[1] + ew)
        rasters.append((th, float(C[r, 0]), float(S[r, 0]), (qxmin[r], qymin[r]), img, rows, cols))
    sh, sw = cv2.getOptimalDFTSize(sh), cv2.getOptimalDFTSize(sw)
    Fa = a.field_fft((sh, sw))
    cands = []
    _climb(ths, lambda r: _score_rotation(rasters[r], Fa, sh, sw, n, thr, centre, ma, cands))
    cands.sort(key=lambda x: -x[0])
    out = []
    for score, T in cands:
        if score < CORR_MIN_SCORE or len(out) >= CORR_PEAKS:
            break
        if all(not _close(T, o[0], CORR_DISTINCT_M, CORR_DISTINCT_RAD) for o in out):
            out.append((T, score))
    return out


def _score_rotation(raster, Fa, sh, sw, n, thr, centre, ma, cands):
    """Correlate one rotation's raster with a's field and append its best shifts to ``cands``. Returns
    how well the rotation scores, for ``_climb``: its best shift's correlation (a fraction of b's
    points) where one reaches CORR_MIN_SCORE, else the highest raw correlation less 1, so that any
    scoring rotation ranks above any other."""
    res = ma.resolution
    th, c, s, qmin, img, rows, cols = raster
    # rfft2 as its two passes, the first over the raster's own rows only (the rest are zeros), and
    # the product formed in place: the same numbers, about a tenth less time than rfft2 and a copy.
    X = scipy_fft.fft(scipy_fft.rfft(img, sw, axis=1), sh, axis=0, overwrite_x=True)
    np.multiply(Fa, np.conj(X, out=X), out=X)
    corr = scipy_fft.irfft2(X, (sh, sw), overwrite_x=True).ravel()
    # corr[dr, dc] / n: b's point in raster cell u lands on a's cell u + (dc, dr), shifts taken
    # modulo the FFT size into the ranges above (any other is a wrapped sum of shifts that cannot
    # score). The best 3 that can reach CORR_MIN_SCORE (the rest are dropped below), found among the
    # few shifts above it rather than by a partition of the whole array.
    flat = np.flatnonzero(corr >= thr)
    if len(flat):
        dr, dc = np.divmod(flat, sw)
        dr, dc = (dr - rows[0]) % sh + rows[0], (dc - cols[0]) % sw + cols[0]
        keep = np.flatnonzero((dr <= rows[1]) & (dc <= cols[1]))
        flat, dr, dc = flat[keep], dr[keep], dc[keep]
    if not len(flat):
        return float(corr.max()) / n - 1.0                 # about half the rotations
    if len(flat) > 3:
        top = np.argpartition(corr[flat], -3)[-3:]
        flat, dr, dc = flat[top], dr[top], dc[top]
    best = float(corr[flat].max()) / n
    cx, cy = c * centre[0] - s * centre[1], s * centre[0] + c * centre[1]
    for f, r_, c_ in zip(flat, dr, dc):
        # p_a = R (p_b - centre) + t': t' puts the raster cell centres on a's cell centres.
        tx = ma.origin_x + int(c_) * res - qmin[0]
        ty = ma.origin_y + int(r_) * res - qmin[1]
        cands.append((float(corr[f] / n), (tx - cx, ty - cy, wrap_angle(th))))
    return best


def _climb(ths, score):
    """Call ``score(r)`` on the rotations ``ths[r]`` worth it, climbing each run of consecutive grid
    steps from its middle: a rotation's neighbour is tried only while the best correlation rises toward
    it. Runs longer than CLIMB_RUN are climbed in pieces of that length (two orientation peaks side by
    side). Returns the indices scored."""
    n_grid = int(round(2.0 * math.pi / CORR_STEP_RAD))
    steps = [int(round((th + math.pi) / CORR_STEP_RAD)) % n_grid for th in ths]
    runs, cur = [], [0]
    for r in range(1, len(steps)):
        if steps[r] == steps[r - 1] + 1:
            cur.append(r)
        else:
            runs.append(cur)
            cur = [r]
    if len(steps):
        if runs and steps[0] == 0 and steps[-1] == n_grid - 1:
            runs[0] = cur + runs[0]                        # the run across -pi
        else:
            runs.append(cur)
    done = {}

    def at(r):
        if r not in done:
            done[r] = score(r)
        return done[r]

    for run in runs:
        for k in range(0, len(run), CLIMB_RUN):
            piece = run[k:k + CLIMB_RUN]
            m = len(piece) // 2
            best = at(piece[m])
            for step in (-1, 1):
                j = m + step
                here = best
                while 0 <= j < len(piece):
                    v = at(piece[j])
                    if v <= here:
                        break
                    here = v
                    j += step
    return sorted(done)


def _rotations(a: _MapData, b: _MapData):
    """The rotations of b into a that the correlative search tries (radians, on its 2 degree grid)."""
    full = np.arange(-math.pi, math.pi, CORR_STEP_RAD)
    ha, hb = a.spectrum(), b.spectrum()
    if ha is None or hb is None:
        return full
    # corr[k] = sum_i ha[i + k] hb[i]: b's orientation phi appears in a at phi + k bins.
    corr = np.fft.irfft(np.fft.rfft(ha) * np.conj(np.fft.rfft(hb)), SPEC_BINS)
    # circular local maxima above zero, in bin order
    peaks = np.flatnonzero((corr > 0) & (corr >= np.roll(corr, 1)) & (corr >= np.roll(corr, -1)))
    if not len(peaks):
        return full
    best = corr[peaks].max()
    peaks = sorted((int(k) for k in peaks if corr[k] >= SPEC_PEAK_FRAC * best), key=lambda k: -corr[k])[:SPEC_PEAKS]
    n = len(full)                                          # grid steps over 360 degrees
    per_bin = (math.pi / SPEC_BINS) / CORR_STEP_RAD        # grid steps per histogram bin
    steps = set()
    for k in peaks:
        for d in range(-SPEC_SPREAD, SPEC_SPREAD + 1):
            j = int(round((k + d) * per_bin))
            for half in (0, n // 2):
                steps.add((j + half + n // 2) % n)         # full[0] is -pi
    return full[sorted(steps)]


def _estimate(a: _MapData, b: _MapData, prior=None):
    """Best verified T_a_b as a PairMatch, or None if no hypothesis or more than one distinct one passes.

    ``prior`` is an earlier T_a_b, tried as one more hypothesis (it is verified like the others). A pair
    whose prior still verifies on its own skips the feature matching and the correlative search (it
    had them when it was first accepted, and the placement is checked against the other maps again in
    ``estimate_transforms``); one whose prior fails gets the full search, the prior among its
    hypotheses."""
    if prior is not None:
        m = _estimate_from(a, b, prior, correlative=False, features=False)
        if m is not None and _close(m.T, prior):
            return m
    return _estimate_from(a, b, prior, correlative=True)


def _estimate_from(a: _MapData, b: _MapData, prior, correlative: bool, features: bool = True):
    res = max(a.meta.resolution, b.meta.resolution)
    pairs = _match(a, b) if features else np.zeros((0, 2), np.int64)
    n = len(pairs)
    hyps = []                                              # (T, inliers)
    if n >= MIN_MATCHES:
        pa = a.kp[pairs[:, 0]].astype(np.float32)
        pb = b.kp[pairs[:, 1]].astype(np.float32)
        left = np.arange(n)
        for _ in range(MAX_HYPOTHESES):
            if len(left) < MIN_MATCHES:
                break
            M, mask = cv2.estimateAffinePartial2D(pb[left], pa[left], method=cv2.RANSAC,
                                                  ransacReprojThreshold=RANSAC_THRESH_CELLS * res,
                                                  maxIters=RANSAC_ITERS, confidence=0.99)
            if M is None:
                break
            inl = mask.ravel().astype(bool)
            k = int(inl.sum())
            if k < MIN_INLIERS:
                break
            if _unit_scale(M):
                # Made rigid: least squares rotation and translation on the inliers.
                hyps.append((kabsch(pb[left[inl]].astype(np.float64), pa[left[inl]].astype(np.float64)), k))
            left = left[~inl]
    if prior is not None:
        hyps.append((tuple(prior), None))
    if correlative:
        hyps += [(T, None) for T, _ in _correlative(a, b)]

    # A cheap look before ICP: a hypothesis whose walls barely meet is not worth refining.
    hyps = [(T0, k) for T0, k in hyps if _verify(a, b, T0, lambda *_: False)[0] >= PRECHECK_AGREEMENT]
    # The widest gate first; a hypothesis whose walls still meet less than PROMISING_AGREEMENT there
    # ends here (144 of 325 in the bench's 30-map merge), the rest go on to the finer gates. All of a
    # pair's hypotheses are aligned together (the same points on the same field; align_many), which
    # also refines those after a second passing one, where the loop below stops: a few pairs.
    wide = align_many([T0 for T0, _ in hyps], b.occ, a.field, res, gates=ICP_GATES[:1], max_points=ICP_MAX_POINTS)
    hyps = [(T0, k, T) for (T0, k), T in zip(hyps, wide) if _verify(a, b, T, lambda *_: False)[0] >= PROMISING_AGREEMENT]
    fine = align_many([T for _, _, T in hyps], b.occ, a.field, res, gates=ICP_GATES[1:], max_points=ICP_MAX_POINTS)

    passing = []                                           # (T, conf, inliers, agree, conflict, overlap)
    rivals = []                                            # near misses, for the ambiguity test only
    for (T0, k, _), T in zip(hyps, fine):
        if not _close(T, T0, 2 * SAME_T_M, 2 * SAME_TH_RAD):
            continue                                       # ICP ran away: the hypothesis was poor
        # The patch only decides a placement that passes the rest of the gate; rivals do not use it.
        agree, conflict, overlap, n_occ, blob = _verify(
            a, b, T, lambda ag, co, ov, no: ag >= MIN_AGREEMENT and co <= MAX_CONFLICT and _enough_overlap(a, ov, no))
        if not _passes(a, agree, conflict, overlap, n_occ, blob):
            # Half the overlap the gate asks for is enough to be a rival: a good fit of a smaller
            # overlap still says the bigger one is not the only explanation.
            if _enough_overlap(a, overlap, n_occ, 0.5):
                rivals.append((T, agree, conflict))
            continue
        if k is None:
            # The prior has no RANSAC support of its own: count the matches it explains.
            k = _support(a, b, pairs, T, res)
            conf = max(k / (8.0 + 0.3 * n), MIN_CONFIDENCE)
        else:
            conf = k / (8.0 + 0.3 * n)
            if conf < MIN_CONFIDENCE:
                continue
        for i, p in enumerate(passing):
            if _close(T, p[0]):
                if conf > p[1]:
                    passing[i] = (T, conf, k, agree, conflict, overlap)
                break
        else:
            passing.append((T, conf, k, agree, conflict, overlap))
            if len(passing) > 1:
                return None                                # ambiguous, whatever the rest show
    if len(passing) != 1:
        return None                                        # nothing fits, or ambiguous
    T, conf, k, agree, conflict, overlap = passing[0]
    for T_r, agree_r, conflict_r in rivals:
        if (not _close(T, T_r) and agree_r >= agree - RIVAL_AGREEMENT_GAP
                and conflict_r <= RIVAL_CONFLICT_RATIO * conflict + RIVAL_CONFLICT_SLACK):
            return None                                    # a distinct near miss fits as well: ambiguous
    return PairMatch(T=(float(T[0]), float(T[1]), float(wrap_angle(T[2]))), confidence=float(conf),
                     inliers=int(k), agreement=float(agree), overlap_cells=int(overlap),
                     conflict=float(conflict), matches=int(n))


def _support(a, b, pairs, T, res):
    """Matches that T explains within the RANSAC threshold."""
    if len(pairs) == 0:
        return 0
    d = np.hypot(*(transform_points(T, b.kp[pairs[:, 1]]) - a.kp[pairs[:, 0]]).T)
    return int((d <= RANSAC_THRESH_CELLS * res).sum())


def estimate_pair(grid_a, meta_a: GridMeta, grid_b, meta_b: GridMeta, prior=None) -> PairMatch | None:
    """Transform of map b's frame into map a's frame from the maps alone, or None if not accepted."""
    # Features at the finer resolution (the coarser map upsampled): coarse cells lose the corners.
    res = min(meta_a.resolution, meta_b.resolution)
    a = _MapData(grid_a, meta_a, res)
    b = _MapData(grid_b, meta_b, res)
    return _estimate(a, b, prior)


# ------------------------------------------------------------------------------------------ all maps

class MergeCache:
    """What ``estimate_transforms`` keeps between calls, keyed by map content (central.mergecache):
    each map's features per working resolution, each pair's result (a PairMatch or None) and the last
    result per set of maps. A map that comes back unchanged is not worked on again; a pair of unchanged
    maps is not matched again; an unchanged set of maps gives the same transforms at once."""

    def __init__(self, maps: int = 64, pairs: int = 8192, results: int = 8):
        self.features = LRU(maps)
        self.pairs = LRU(pairs)
        self.results = LRU(results)
        self.joint = LRU(maps * 4)
        self.checks = LRU(pairs)
        self.matched = 0                                   # pairs matched (not found in the cache)

    def clear(self):
        self.features.clear()
        self.pairs.clear()
        self.results.clear()
        self.joint.clear()
        self.checks.clear()
        self.matched = 0


_CACHE = MergeCache()


def estimate_transforms(maps, anchor: int | None = None, previous: dict | None = None,
                        cache: MergeCache | None | bool = None) -> dict:
    """Transforms ``{robot id: (x, y, theta)}`` of every map placeable in the anchor's frame.

    ``maps`` is ``{robot id: (grid, GridMeta)}``. The anchor (default: the lowest id whose map knows a
    cell) gets (0, 0, 0). Maps joined to it by no chain of accepted pairs are left out. ``previous`` (an
    earlier result) supplies one more hypothesis per pair, verified like the feature ones.

    Incremental: ``cache`` (default: the module's; ``False``: none, every pair matched afresh) holds the
    features and pair results of maps seen before, by content, so only new or changed maps are matched.
    Pairs are matched only while they join two maps not yet connected by accepted pairs: a spanning
    tree needs n - 1 edges, not n (n - 1) / 2. Pairs with a prior (both maps in ``previous``) go first,
    since a prior that still verifies needs no correlative search; then pairs whose ORB hypotheses
    alone verify; then the rest.
    """
    ids = sorted(i for i, (g, m) in maps.items() if np.any(np.asarray(g) != UNKNOWN))
    if anchor is None:
        if not ids:
            return {}
        anchor = ids[0]
    if anchor not in ids:
        return {}
    if cache is False:
        cache = MergeCache(maps=len(ids) * 2 + 2, pairs=1, results=1)
    elif cache is None:
        cache = _CACHE
    keys = {i: map_key(*maps[i]) for i in ids}
    whole = (anchor, tuple((i, keys[i]) for i in ids))
    done = cache.results.get(whole)
    if done is not None:
        return dict(done)

    def data(i, res):                                      # features per map and working resolution
        k = (keys[i], res)
        d = cache.features.get(k)
        if d is None:
            d = _MapData(maps[i][0], maps[i][1], res)
            cache.features.put(k, d)
        return d

    previous = previous or {}
    # Components of accepted pairs, each with its members' poses in the frame of its root.
    comp = {i: {i: (0.0, 0.0, 0.0)} for i in ids}
    root = {i: i for i in ids}

    def join(i, j, m):
        """Accept m (T_i_j) if the two components it joins agree where their maps overlap."""
        if m is None or root[i] == root[j]:
            return
        A, B = comp[root[i]], comp[root[j]]
        # pose of B's members in A's root frame: P_i T_i_j inv(P_j) P_k
        link = compose(compose(A[i], m.T), invert(B[j]))
        moved = {k: compose(link, P) for k, P in B.items()}
        if not _consistent(A, moved, lambda k: data(k, maps[k][1].resolution), keys, cache.checks):
            return                                         # a chain elsewhere says this pair is wrong
        ra, rb = root[i], root[j]
        A.update(moved)
        for k in moved:
            root[k] = ra
        del comp[rb]

    pairs = list(itertools.combinations(ids, 2))
    res_of = {(i, j): min(maps[i][1].resolution, maps[j][1].resolution) for i, j in pairs}
    todo = []
    for i, j in pairs:                                     # unchanged pairs: their result as it was
        k = (keys[i], keys[j], res_of[(i, j)])
        if k in cache.pairs:
            join(i, j, cache.pairs.get(k))
        else:
            todo.append((i, j))
    def match(i, j, prior):
        res = res_of[(i, j)]
        m = _estimate(data(i, res), data(j, res), prior)
        cache.matched += 1
        # A pair's result depends on its prior only when the prior verifies, and then it is the same
        # placement; kept by content, so a changed map misses.
        cache.pairs.put((keys[i], keys[j], res), m)
        join(i, j, m)

    # Each pair still to match is matched only while it would join two components. First the pairs
    # whose previous transforms make their maps overlap, most overlap first: a prior that verifies costs
    # an ICP and a check, while a prior of maps far apart fails and costs the full search. Then the rest
    # in id order, in two passes (below). (Ordering those by mutual ORB matches among 300 keypoints a
    # map put overlapping pairs first, 30 of the first 30, but scoring 435 pairs cost 0.8 s and the last
    # maps to join still went through many failed pairs: 138 matched instead of 95 on the bench's seed 1.)
    with_prior = []
    rest = []
    for i, j in todo:
        if i in previous and j in previous:
            prior = compose(invert(previous[i]), previous[j])
            a, b = data(i, res_of[(i, j)]), data(j, res_of[(i, j)])
            area = _box_overlap(a, b, prior)
            if area > 0.0:
                with_prior.append((-area, i, j, prior))
                continue
        rest.append((i, j))
    for _, i, j, prior in sorted(with_prior):
        if root[i] != root[j]:
            match(i, j, prior)
    # The rest in two passes. First, a pair is matched only if its ORB hypotheses alone (no correlative
    # search) already give one verified placement: a cheap look (about a fifth of a full match), so a
    # pair that fails, most of those tried, costs only the look. Then the pairs that failed it, while they
    # would still join two components: maps that ORB cannot place. Every accepted pair has had the full
    # search either way; this only changes which pairs are tried first (office seed 2: 31 full matches
    # instead of 127).
    deferred = []
    for i, j in rest:
        if root[i] != root[j]:
            prior = compose(invert(previous[i]), previous[j]) if i in previous and j in previous else None
            res = res_of[(i, j)]
            if _estimate_from(data(i, res), data(j, res), prior, correlative=False) is not None:
                match(i, j, prior)
            else:
                deferred.append((i, j, prior))
    for i, j, prior in deferred:
        if root[i] != root[j]:
            match(i, j, prior)

    # The anchor's component, in the anchor's frame: a spanning tree of accepted, consistent pairs.
    A = comp[root[anchor]]
    to_anchor = invert(A[anchor])
    placed = {k: compose(to_anchor, P) for k, P in A.items()}
    placed[anchor] = (0.0, 0.0, 0.0)

    if len(placed) > 1:
        # Refined on the maps themselves rather than by a pose graph over the pair estimates: those
        # errors are correlated between rotation and translation (the lever arm to each robot's start),
        # and a diagonal-weighted least squares spread them instead of removing them.
        own = {i: data(i, maps[i][1].resolution) for i in placed}
        for _ in range(JOINT_ROUNDS):
            placed = _joint_icp(placed, anchor, own, keys, cache.joint)
    out = {i: (float(t[0]), float(t[1]), float(wrap_angle(t[2]))) for i, t in placed.items()}
    cache.results.put(whole, dict(out))
    return out


def _box(d: _MapData, P):
    """Axis-aligned box ((x_lo, y_lo), (x_hi, y_hi)) of map d's grid placed by P. In plain floats (the
    same arithmetic as transform_points): a merge takes hundreds of boxes of four corners each, where
    numpy's per-call cost was most of the time."""
    m = d.meta
    h, w = d.grid.shape
    c, s = math.cos(P[2]), math.sin(P[2])
    x0, y0 = m.origin_x, m.origin_y
    x1, y1 = m.origin_x + w * m.resolution, m.origin_y + h * m.resolution
    xs = [c * x - s * y + P[0] for x, y in ((x0, y0), (x1, y0), (x0, y1), (x1, y1))]
    ys = [s * x + c * y + P[1] for x, y in ((x0, y0), (x1, y0), (x0, y1), (x1, y1))]
    return (min(xs), min(ys)), (max(xs), max(ys))


def _boxes_meet(lo_a, hi_a, lo_b, hi_b) -> bool:
    """Whether two axis-aligned boxes ((x, y) corners, as ``_box`` gives them) touch or overlap."""
    return lo_a[0] <= hi_b[0] and lo_a[1] <= hi_b[1] and lo_b[0] <= hi_a[0] and lo_b[1] <= hi_a[1]


def _box_overlap(a: _MapData, b: _MapData, T_a_b):
    """Area (m^2) shared by a's grid box and b's placed in a by T_a_b (b's box made axis-aligned)."""
    lo_a, hi_a = _box(a, (0.0, 0.0, 0.0))
    lo_b, hi_b = _box(b, T_a_b)
    dx = min(hi_a[0], hi_b[0]) - max(lo_a[0], lo_b[0])
    dy = min(hi_a[1], hi_b[1]) - max(lo_a[1], lo_b[1])
    return float(dx * dy) if dx > 0 and dy > 0 else 0.0


def _consistent(A, B, data, keys=None, memo=None):
    """Whether two groups of placed maps (``{id: pose}`` in one frame) agree: no map of one puts a long
    wall in the other's free space (conflict over MAX_CONFLICT and a patch over CONSISTENT_BLOB_M).
    A pair check alone cannot see that a crop of one office fits an identical office down the corridor;
    the maps already joined to either side can, where they overlap the other side's.

    ``memo`` keeps each map pair's verdict by both maps' content (``keys``) and their relative pose to
    a micrometre: a re-merge re-joins the cached pairs, and most relative poses come out the same."""
    boxes = {k: _box(data(k), P) for k, P in {**A, **B}.items()}
    for k, Pk in A.items():
        for l, Pl in B.items():
            (lo_k, hi_k), (lo_l, hi_l) = boxes[k], boxes[l]
            if not _boxes_meet(lo_k, hi_k, lo_l, hi_l):
                continue
            T = compose(invert(Pk), Pl)
            key = None
            if memo is not None and keys is not None:
                key = (keys[k], keys[l], round(T[0], 6), round(T[1], 6), round(T[2], 8))
                bad = memo.get(key)
            if key is None or bad is None:
                a, b = data(k), data(l)
                _, conflict, overlap, n_occ, blob = _verify(
                    a, b, T, lambda ag, co, ov, no: co > MAX_CONFLICT and _enough_overlap(a, ov, no, 0.5))
                bad = bool(_enough_overlap(a, overlap, n_occ, 0.5) and conflict > MAX_CONFLICT
                           and blob > CONSISTENT_BLOB_M)
                if key is not None:
                    memo.put(key, bad)
            if bad:
                return False
    return True


def _points_field(pts, lo, cell):
    """DistanceField of points (m) rasterised on a lattice of ``cell`` metres from ``lo``: the others'
    walls of a joint refinement, placed off their own lattices, to align a map to by table lookup."""
    u = np.floor((pts - lo) / cell).astype(np.int64)
    w, h = u.max(0) + 1
    mask = np.zeros((int(h), int(w)), np.uint8)
    mask[u[:, 1], u[:, 0]] = 1
    return DistanceField(mask, cell, (float(lo[0]), float(lo[1])))


def _joint_icp(placed, anchor, data, keys=None, memo=None):
    """Align each placed map's walls near its start (START_AREA_M) against the others' occupied cells
    in the common frame, a bounded nudge (Gauss-Seidel: maps in the order they joined, each against
    the others' latest poses).

    ``memo`` (an LRU) keeps each map's refined pose by the anchor and the map's content (``keys``). In a
    re-merge, an unchanged map keeps its earlier refined pose without an ICP if its new chained pose is
    within the nudge (MAX_REFINE_T_M, MAX_REFINE_TH_RAD) of the chained pose it was refined from: the
    same walls, and a spanning tree that changed elsewhere moves a chained pose by millimetres. Only new
    and changed maps are refined again (against all the others). Keyed by the map alone, not by its
    neighbours as well: 6 to 10 m maps of a 15 x 23 m office all come near each other, so any change
    would refine all of them (1.6 s of a 2.2 s re-merge of 30 maps, 4 of them grown).
    """
    out = dict(placed)
    walls = {}                                             # j: (pose, walls in the common frame, lo, hi)

    def box(j):                                            # walls' bounding box in the common frame
        w = walls.get(j)
        if w is None or w[0] != out[j]:
            p = transform_points(out[j], data[j].occ)
            lo, hi = p.min(0) - JOINT_BOX_MARGIN_M, p.max(0) + JOINT_BOX_MARGIN_M
            w = walls[j] = (out[j], p, (float(lo[0]), float(lo[1])), (float(hi[0]), float(hi[1])))
        return w[1:]

    def neighbours(i, lo, hi, first=False):
        """Maps whose walls come near i's (no others can be within the ICP gates); only the first
        one found if ``first`` (whether there is any)."""
        out_ids = []
        for j in placed:
            if j != i and len(data[j].occ):
                _, lo_j, hi_j = box(j)
                if _boxes_meet(lo, hi, lo_j, hi_j):
                    out_ids.append(j)
                    if first:
                        break
        return out_ids

    for i in placed:
        if i == anchor:
            continue
        if not len(data[i].occ):
            continue
        _, lo, hi = box(i)
        key = hit = None
        if memo is not None and keys is not None:
            key = (anchor, keys[i])
            hit = memo.get(key)
            if hit is not None and not _close(out[i], hit[0], MAX_REFINE_T_M, MAX_REFINE_TH_RAD):
                hit = None
        # A map kept at its earlier refined pose needs only to know that some other is near it.
        near_ids = neighbours(i, lo, hi, first=hit is not None)
        if not near_ids:
            continue
        if hit is not None:
            out[i] = hit[1]
            continue
        chained = out[i]
        # Only the others' walls within JOINT_BOX_MARGIN_M of i's box can be within the gates of a
        # nudge; the rest of the building only makes the field bigger.
        dst = []
        for j in near_ids:
            p = box(j)[0]
            x, y = p[:, 0], p[:, 1]
            dst.append(p[(x >= lo[0]) & (x <= hi[0]) & (y >= lo[1]) & (y <= hi[1])])
        dst = np.concatenate(dst)
        if len(dst) < 10:
            continue
        res = data[i].meta.resolution
        src = data[i].occ
        field = _points_field(dst, lo, res / JOINT_FIELD_SUBCELLS)
        near = src[np.hypot(src[:, 0], src[:, 1]) <= START_AREA_M]
        if len(near):
            # Only where the others mapped the start area too: walls there must have partners.
            p = transform_points(out[i], near)
            d, _, _ = field.sample(p[:, 0], p[:, 1])
            if int((d <= 2.0 * res).sum()) >= START_AREA_MIN_CELLS:
                src = near
        T = align_to_field(out[i], src, field, res, gates=JOINT_GATES, max_points=ICP_FINAL_POINTS)
        if _close(T, out[i], MAX_REFINE_T_M, MAX_REFINE_TH_RAD):
            out[i] = T
        if key is not None:
            memo.put(key, (chained, out[i]))
    return out
