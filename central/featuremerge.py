"""Map merging without known start poses (``merge: features``): transforms estimated from the maps alone.

As in multirobot_map_merge, each pair of maps is matched with image features (ORB, 2-NN both ways with
a ratio test) and ``cv2.estimateAffinePartial2D`` with RANSAC; transforms are chained over a maximum
spanning tree of accepted pairs and refined (each map re-aligned by ICP on the others). Unlike it:

- keypoints are converted to metres in their map's own frame (resolution and origin) before any
  estimation, so every transform is in metres and radians and maps of different resolutions match;
- the similarity from RANSAC must have scale 1 within ``SCALE_TOL`` and is made rigid;
- small maps give ORB too few repeatable corners, so an exhaustive correlative search (every rotation,
  FFT over translations) adds its best distinct peaks as hypotheses of their own;
- each hypothesis is refined by ICP on occupied cells and then verified geometrically: walls of one map
  must land on walls of the other, not in its free space. A pair with two distinct hypotheses that both
  pass (self-similar rooms) is rejected as ambiguous rather than guessed;
- a map connected to the anchor by no accepted pair is left out, never placed by a guess.

A transform ``(x, y, theta)`` maps a robot frame to the common frame, ``p_common = R(theta) p + (x, y)``
(docs/architecture.md "Conventions"); the common frame is the anchor robot's frame.
"""
from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta
from mapcore.poses import compose, invert, wrap_angle
from mapcore.registration import icp, kabsch, transform_points

__all__ = ["PairMatch", "estimate_pair", "estimate_transforms"]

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
ICP_MAX_POINTS = 1500         # per hypothesis; the final joint refinement uses more
ICP_FINAL_POINTS = 6000
# The final refinement aligns the walls near each robot's start: the transform is the start pose, and a
# SLAM map is most accurate around where it began (drift grows with the path). Fewer walls than this
# there that the other maps also have: all of them.
START_AREA_M = 4.0
START_AREA_MIN_CELLS = 300
JOINT_ROUNDS = 1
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
        grid = np.asarray(grid)
        self.grid, self.meta = grid, meta
        wg, wm = _resample(grid, meta, work_res)
        # Padded so that walls at the map's edge still get keypoints (ORB skips a border of a patch).
        img = cv2.copyMakeBorder(_render(wg), ORB_PATCH, ORB_PATCH, ORB_PATCH, ORB_PATCH,
                                 cv2.BORDER_CONSTANT, value=255)
        kps, desc = _detector().detectAndCompute(img, None)
        if kps:
            # (col, row) of the work grid, cell centres at integers
            uv = np.array([k.pt for k in kps], np.float64) - ORB_PATCH
            self.kp = np.column_stack((wm.origin_x + (uv[:, 0] + 0.5) * wm.resolution,
                                       wm.origin_y + (uv[:, 1] + 0.5) * wm.resolution))
            self.desc = desc
        else:
            self.kp, self.desc = np.zeros((0, 2)), None
        occ = (grid != FREE) & (grid != UNKNOWN)
        rr, cc = np.nonzero(occ)
        self.occ = np.column_stack((meta.origin_x + (cc + 0.5) * meta.resolution,
                                    meta.origin_y + (rr + 0.5) * meta.resolution))
        self.tree = cKDTree(self.occ) if len(self.occ) else None
        # Cell classes: 0 unknown, 1 free, 2 occupied; distance (cells) to the nearest occupied cell.
        self.cls = np.zeros(grid.shape, np.uint8)
        self.cls[grid == FREE] = 1
        self.cls[occ] = 2
        self.dist = cv2.distanceTransform((~occ).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
        self._coarse = None

    def coarse(self):
        """(field, meta, wall points) at CORR_RES_M for the correlative search: the field is
        exp(-d^2 / 2 sigma^2) of the distance d to a wall, minus CORR_FREE_PENALTY on free cells more
        than two cells from any wall; the wall points are the coarse occupied cell centres (metres)."""
        if self._coarse is None:
            g, m = _resample(self.grid, self.meta, max(CORR_RES_M, self.meta.resolution))
            occ = g == OCCUPIED
            d = cv2.distanceTransform((~occ).view(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * m.resolution
            field = np.exp(-(d * d) / (2.0 * CORR_SIGMA_M ** 2)).astype(np.float32)
            field[(g == FREE) & (d > 2.0 * m.resolution)] -= CORR_FREE_PENALTY
            rr, cc = np.nonzero(occ)
            pts = np.column_stack((m.origin_x + (cc + 0.5) * m.resolution, m.origin_y + (rr + 0.5) * m.resolution))
            self._coarse = (field, m, pts)
        return self._coarse


# ------------------------------------------------------------------------------------------- matching

_MATCHER = cv2.BFMatcher(cv2.NORM_HAMMING)


def _ratio_matches(d1, d2):
    out = {}
    for pair in _MATCHER.knnMatch(d1, d2, k=2):
        if len(pair) == 2 and pair[0].distance < RATIO * pair[1].distance:
            out[pair[0].queryIdx] = pair[0].trainIdx
    return out


def _match(a: _MapData, b: _MapData):
    """Index pairs (i in a, j in b) passing the ratio test in both directions and mutual."""
    if a.desc is None or b.desc is None or len(a.kp) < 2 or len(b.kp) < 2:
        return np.zeros((0, 2), np.int64)
    ab = _ratio_matches(a.desc, b.desc)
    ba = _ratio_matches(b.desc, a.desc)
    pairs = [(i, j) for i, j in ab.items() if ba.get(j) == i]
    return np.array(pairs, np.int64).reshape(-1, 2)


def _unit_scale(M):
    """Whether a 2x3 similarity has scale 1 within SCALE_TOL: both maps are in metres, so any other
    scale is a wrong match, not a unit mismatch to absorb."""
    return abs(math.hypot(M[0, 0], M[1, 0]) - 1.0) <= SCALE_TOL


def _warp_into(a: _MapData, b: _MapData, T_a_b):
    """b's cell classes and wall distances (in b cells) sampled at a's cell centres (nearest)."""
    ra, rb = a.meta.resolution, b.meta.resolution
    c, s = math.cos(T_a_b[2]), math.sin(T_a_b[2])
    Rt = np.array([[c, s], [-s, c]])                       # R^T
    oa = np.array([a.meta.origin_x + 0.5 * ra, a.meta.origin_y + 0.5 * ra])
    ob = np.array([b.meta.origin_x, b.meta.origin_y])
    # a cell (col, row) -> b cell coordinate with centres at integers: (R^T (p_a - t) - o_b) / rb - 0.5
    A = Rt * (ra / rb)
    off = (Rt @ (oa - np.array(T_a_b[:2])) - ob) / rb - 0.5
    M = np.hstack((A, off[:, None])).astype(np.float64)
    h, w = a.grid.shape
    flags = cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP
    cls = cv2.warpAffine(b.cls, M, (w, h), flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    dist = cv2.warpAffine(b.dist, M, (w, h), flags=flags, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return cls, dist * (rb / ra)


def _verify(a: _MapData, b: _MapData, T_a_b):
    """(agreement, conflict, overlap cells, occupied cells in the overlap) of b placed in a by T_a_b.

    Counted on a's lattice. Agreement: occupied cells of either map in the overlap with an occupied
    cell of the other within AGREE_TOL_CELLS. Conflict: those lying in the other map's free space
    farther than that from its walls (a wall of one map across a room of the other)."""
    bcls, bdist = _warp_into(a, b, T_a_b)
    coarse = max(a.meta.resolution, b.meta.resolution)
    tol = AGREE_TOL_CELLS * coarse / a.meta.resolution
    both = (a.cls > 0) & (bcls > 0)
    overlap = int(both.sum())
    a_occ = both & (a.cls == 2)
    b_occ = both & (bcls == 2)
    n_occ = int(a_occ.sum() + b_occ.sum())
    if n_occ == 0:
        return 0.0, 1.0, overlap, 0
    matched = int((a_occ & (bdist <= tol)).sum() + (b_occ & (a.dist <= tol)).sum())
    bad = (a_occ & (bcls == 1) & (bdist > tol)) | (b_occ & (a.cls == 1) & (a.dist > tol))
    conflict = int((a_occ & (bcls == 1) & (bdist > tol)).sum() + (b_occ & (a.cls == 1) & (a.dist > tol)).sum())
    n, _, stats, _ = cv2.connectedComponentsWithStats(bad.view(np.uint8), connectivity=8)
    # Longest side (m) of the largest conflict patch.
    blob = (float(np.maximum(stats[1:, cv2.CC_STAT_WIDTH], stats[1:, cv2.CC_STAT_HEIGHT]).max()) * a.meta.resolution
            if n > 1 else 0.0)
    return matched / n_occ, conflict / n_occ, overlap, n_occ, blob


def _enough_overlap(a, overlap, n_occ, share=1.0):
    """At least ``share`` of the shared room and wall the gate asks for (counted on a's lattice)."""
    res = a.meta.resolution
    return overlap * res * res >= share * MIN_OVERLAP_M2 and n_occ * res >= share * MIN_OVERLAP_WALL_M


def _passes(a, agreement, conflict, overlap, n_occ, blob):
    return (agreement >= MIN_AGREEMENT and conflict <= MAX_CONFLICT and blob <= MAX_CONFLICT_BLOB_M
            and _enough_overlap(a, overlap, n_occ))


def _correlative(a: _MapData, b: _MapData):
    """Distinct T_a_b hypotheses ``[(T, score)]``, best first, from an exhaustive correlative search.

    For every rotation (CORR_STEP_RAD apart) b's coarse wall points are rasterised and cross-correlated
    with a's coarse field by FFT, which scores every translation at once (Olson 2009's correlative
    matching, on whole maps). Peaks closer than CORR_DISTINCT_M / CORR_DISTINCT_RAD to a better one are
    the same hypothesis. Each is only a start: ``_estimate`` refines and verifies it like an ORB one.
    """
    fa, ma, _ = a.coarse()
    _, _, pb = b.coarse()
    if len(pb) < 10 or not np.any(fa > 0.5):
        return []
    res = ma.resolution
    ha, wa = fa.shape
    ext = int(math.ceil(2.0 * np.abs(pb - pb.mean(0)).max() / res)) + 3   # any rotation of b fits
    sh, sw = cv2.getOptimalDFTSize(ha + ext), cv2.getOptimalDFTSize(wa + ext)
    Fa = np.fft.rfft2(fa, (sh, sw))
    centre = pb.mean(0)
    q0 = pb - centre
    n = float(len(pb))
    cands = []
    for th in np.arange(-math.pi, math.pi, CORR_STEP_RAD):
        c, s = math.cos(th), math.sin(th)
        q = np.column_stack((c * q0[:, 0] - s * q0[:, 1], s * q0[:, 0] + c * q0[:, 1]))
        qmin = q.min(0)
        u = np.floor((q - qmin) / res).astype(np.int64)
        img = np.zeros((sh, sw), np.float32)
        np.add.at(img, (u[:, 1], u[:, 0]), 1.0)
        corr = np.fft.irfft2(Fa * np.conj(np.fft.rfft2(img)), (sh, sw)) / n
        # corr[dr, dc]: b's point in raster cell u lands on a's cell u + (dc, dr); negative shifts wrap.
        flat = np.argpartition(corr.ravel(), -3)[-3:]
        cx, cy = c * centre[0] - s * centre[1], s * centre[0] + c * centre[1]
        for f in flat:
            dr, dc = divmod(int(f), sw)
            dr = dr - sh if dr > sh - ext else dr
            dc = dc - sw if dc > sw - ext else dc
            # p_a = R (p_b - centre) + t': t' puts the raster cell centres on a's cell centres.
            tx = ma.origin_x + dc * res - qmin[0]
            ty = ma.origin_y + dr * res - qmin[1]
            cands.append((float(corr.ravel()[f]), (tx - cx, ty - cy, wrap_angle(th))))
    cands.sort(key=lambda x: -x[0])
    out = []
    for score, T in cands:
        if score < CORR_MIN_SCORE or len(out) >= CORR_PEAKS:
            break
        if all(not _close(T, o[0], CORR_DISTINCT_M, CORR_DISTINCT_RAD) for o in out):
            out.append((T, score))
    return out


def _estimate(a: _MapData, b: _MapData, prior=None):
    """Best verified T_a_b as a PairMatch, or None if no hypothesis or more than one distinct one passes.

    ``prior`` is an earlier T_a_b, tried as one more hypothesis (it is verified like the others). A pair
    whose prior still verifies skips the correlative search (it had it when it was first accepted)."""
    if prior is not None:
        m = _estimate_from(a, b, prior, correlative=False)
        if m is not None and _close(m.T, prior):
            return m
    return _estimate_from(a, b, prior, correlative=True)


def _estimate_from(a: _MapData, b: _MapData, prior, correlative: bool):
    res = max(a.meta.resolution, b.meta.resolution)
    pairs = _match(a, b)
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

    passing = []                                           # (T, conf, inliers, agree, conflict, overlap)
    rivals = []                                            # near misses, for the ambiguity test only
    for T0, k in hyps:
        # A cheap look before ICP: a hypothesis whose walls barely meet is not worth refining.
        if _verify(a, b, T0)[0] < PRECHECK_AGREEMENT:
            continue
        T = icp(T0, b.occ, a.tree, a.occ, res, max_points=ICP_MAX_POINTS)
        if not _close(T, T0, 2 * SAME_T_M, 2 * SAME_TH_RAD):
            continue                                       # ICP ran away: the hypothesis was poor
        agree, conflict, overlap, n_occ, blob = _verify(a, b, T)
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

def estimate_transforms(maps, anchor: int | None = None, previous: dict | None = None) -> dict:
    """Transforms ``{robot id: (x, y, theta)}`` of every map placeable in the anchor's frame.

    ``maps`` is ``{robot id: (grid, GridMeta)}``. The anchor (default: the lowest id whose map knows a
    cell) gets (0, 0, 0). Maps joined to it by no chain of accepted pairs are left out. ``previous`` (an
    earlier result) supplies one more hypothesis per pair, verified like the feature ones.
    """
    ids = sorted(i for i, (g, m) in maps.items() if np.any(np.asarray(g) != UNKNOWN))
    if anchor is None:
        if not ids:
            return {}
        anchor = ids[0]
    if anchor not in ids:
        return {}
    cache = {}

    def data(i, res):                                      # features per map and working resolution
        if (i, res) not in cache:
            cache[(i, res)] = _MapData(maps[i][0], maps[i][1], res)
        return cache[(i, res)]

    previous = previous or {}

    edges = {}                                             # (i, j) with i < j -> PairMatch (T_i_j)
    for i, j in itertools.combinations(ids, 2):
        prior = None
        if i in previous and j in previous:
            prior = compose(invert(previous[i]), previous[j])
        res = min(maps[i][1].resolution, maps[j][1].resolution)
        m = _estimate(data(i, res), data(j, res), prior)
        if m is not None:
            edges[(i, j)] = m

    def edge_T(i, j):                                      # T_i_j from either stored direction
        return edges[(i, j)].T if (i, j) in edges else invert(edges[(j, i)].T)

    # Maximum spanning tree by confidence from the anchor (Prim).
    placed = {anchor: (0.0, 0.0, 0.0)}
    while True:
        best = None
        for (i, j), m in edges.items():
            for u, v in ((i, j), (j, i)):
                if u in placed and v not in placed and (best is None or m.confidence > best[0]):
                    best = (m.confidence, u, v)
        if best is None:
            break
        _, u, v = best
        placed[v] = compose(placed[u], edge_T(u, v))

    if len(placed) > 1:
        # Refined on the maps themselves rather than by a pose graph over the pair estimates: those
        # errors are correlated between rotation and translation (the lever arm to each robot's start),
        # and a diagonal-weighted least squares spread them instead of removing them.
        own = {i: data(i, maps[i][1].resolution) for i in placed}
        for _ in range(JOINT_ROUNDS):
            placed = _joint_icp(placed, anchor, own)
    return {i: (float(t[0]), float(t[1]), float(wrap_angle(t[2]))) for i, t in placed.items()}


def _joint_icp(placed, anchor, data):
    """Align each placed map's walls near its start (START_AREA_M) against the others' occupied cells
    in the common frame, a bounded nudge."""
    out = dict(placed)
    for i in placed:
        if i == anchor:
            continue
        others = [transform_points(out[j], data[j].occ) for j in placed if j != i and len(data[j].occ)]
        if not others:
            continue
        dst = np.concatenate(others)
        res = data[i].meta.resolution
        src = data[i].occ
        tree = cKDTree(dst)
        near = src[np.hypot(src[:, 0], src[:, 1]) <= START_AREA_M]
        if len(near):
            # Only where the others mapped the start area too: walls there must have partners.
            d, _ = tree.query(transform_points(out[i], near), distance_upper_bound=2.0 * res)
            if int(np.isfinite(d).sum()) >= START_AREA_MIN_CELLS:
                src = near
        T = icp(out[i], src, tree, dst, res, gates=(2.0, 1.5), max_points=ICP_FINAL_POINTS)
        if _close(T, out[i], MAX_REFINE_T_M, MAX_REFINE_TH_RAD):
            out[i] = T
    return out
