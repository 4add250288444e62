"""Loop-closure verification between two submaps: exhaustive correlative search, ICP, and a strict gate.

Two rigid submaps, each a local occupancy grid in its own frame (float log-odds, or the int8 ternary
grid of mapcore.grid), and a guess of B's frame in A's frame (from the pose graph) go in; out comes a
refined T_ab and whether it may become a loop edge (``SubmapMatch.accepted``, ``.reason``).

1. **Search** (Olson 2009, "real-time correlative scan matching"; Cartographer's constraint search,
   Hess et al. 2016): every rotation within ``search_th`` of the guess (steps that move B's walls by
   about one coarse cell) and every translation within ``search_xy`` (coarse-cell steps) is scored:
   the mean over B's wall points of A's likelihood field ``exp(-d^2 / 2 sigma^2)`` (d the distance to
   A's nearest wall), minus a penalty where a wall of B lands in A's observed free space away from
   A's walls (a wall across a room is evidence against the pose, unknown space is not). The volume is
   computed whole (no branch and bound) because the gate needs the runners-up, not only the best.
2. **Candidates:** the best poses, greedily, each at least ``distinct_m`` (rms displacement of B's
   walls) from those kept, are refined by ICP (``mapcore.registration.icp``) and scored again on the
   finer field.
3. **Gate:** the best refined pose must explain B's walls (``min_fit``) over enough shared wall
   (``min_overlap_m``), neither submap's walls may cross the other's free space (``max_conflict``),
   and it must be unique: no distinct runner-up sharing at least half as much wall may fit it better
   than ``max_rival_ratio`` of the best's fit.
   In a featureless corridor every shift along it scores the same, so such a pair is refused as
   ambiguous rather than guessed (the rule central's feature merging applies to whole maps).

``SubmapMatch.hessian`` is the point-to-line normal matrix of B's walls at the result (as in the scan
gate, agents/scan_gate.py), for the loop edge's information (``SubmapMatch.information``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np
from scipy.spatial import cKDTree

from mapcore.grid import FREE, OCCUPIED, GridMeta
from mapcore.poses import relative, wrap_angle
from mapcore.registration import icp, transform_points

__all__ = ["SubmapMatchParams", "SubmapMatch", "SubmapView", "prepare", "match", "match_submaps",
           "displacement"]


@dataclass(frozen=True)
class SubmapMatchParams:
    """Tuning of ``match``. Distances in metres, angles in radians."""

    occ_threshold: float = 0.6  # log-odds: occupied at or above (agents/mapping.py LogOddsGrid)
    free_threshold: float = -0.35  # log-odds: free at or below
    search_xy: float = 1.0  # half-width of the translation window around the guess
    search_th: float = math.radians(20.0)  # half-width of the rotation window
    coarse_m: float = 0.10  # translation step of the search, and B's wall points thinned to one per cell of it
    sigma_coarse: float = 0.10  # likelihood field of the search: wide enough not to miss between steps
    sigma_fine: float = 0.05  # likelihood field of the refined score (the tracker's sigma)
    free_penalty: float = 0.5  # score of a wall point in the other map's free space
    conflict_m: float = 0.15  # free space this far from every wall contradicts a wall (three 5 cm cells)
    max_points: int = 1500  # B's wall points given to ICP and the fine score
    n_candidates: int = 8  # refined candidates
    distinct_m: float = 0.3  # two poses whose rms wall displacement is below this are one hypothesis
    icp_gates: tuple = (4.0, 2.0, 1.5)  # ICP's shrinking correspondence gates, in cells of A
    min_wall_m: float = 5.0  # each submap needs this much wall (cells x resolution): else few_points
    min_overlap_m: float = 4.0  # wall of B landing in A's observed area at the result
    min_overlap_frac: float = 0.25  # ... and this share of B's wall
    min_fit: float = 0.55  # mean fine field over B's overlapping wall
    max_conflict: float = 0.05  # share of either submap's overlapping wall in the other's free space
    max_rival_ratio: float = 0.9  # the best distinct runner-up's fit over the best's


@dataclass
class SubmapView:
    """A submap prepared for matching (``prepare``), reusable against many others."""

    meta: GridMeta
    shape: tuple
    pts: np.ndarray  # (N, 2) wall cell centres, submap frame
    normals: np.ndarray  # (N, 2) unit normals of the walls at pts (NaN where not line-like)
    coarse_pts: np.ndarray  # (M, 2) pts thinned to one per coarse cell
    field_coarse: np.ndarray  # search score map: coarse field minus the free-space penalty
    field_fine: np.ndarray  # fine field minus the free-space penalty
    known: np.ndarray  # observed cells, grown by conflict_m (wall points behind a wall still count)
    conflict: np.ndarray  # free cells farther than conflict_m from every wall
    tree: cKDTree | None


@dataclass
class SubmapMatch:
    """Outcome of ``match``. ``T``: B's frame in A's frame (the best refined pose, also when refused).
    ``reason``: "ok", "few_points", "no_candidate", "small_overlap", "low_fit", "conflict", "ambiguous".
    ``score``: the search score at T (mean over all of B's wall of field minus penalty); ``fit``: the mean
    field over B's wall that lands in A's observed area; ``overlap_m``: that wall in metres;
    ``conflict``: the larger share, either way, of overlapping wall in the other's free space;
    ``rival_T`` / ``rival_fit`` / ``rival_score``: the distinct runner-up that fits the shared wall best
    (None / 0 when there was none);
    ``hessian``: point-to-line normal matrix sum J^T J, J = [n, (R p) x n], of B's overlapping wall
    points at T (per unit point sigma); ``n_overlap``: those points."""

    accepted: bool
    reason: str
    T: tuple
    score: float = 0.0
    fit: float = 0.0
    overlap_m: float = 0.0
    conflict: float = 1.0
    rival_T: tuple | None = None
    rival_score: float = 0.0
    rival_fit: float = 0.0
    hessian: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    n_overlap: int = 0

    def information(self, point_sigma: float = 0.05, n_eff: float = 50.0) -> np.ndarray:
        """Information of the loop edge: the geometry of ``hessian`` (which directions the walls
        constrain) scaled as ``n_eff`` independent points of std ``point_sigma``. Neighbouring wall cells
        are not independent measurements (they share the scans and the poses that drew them), so the
        raw sum would claim millimetres; Cartographer uses fixed loop-closure weights for the same reason."""
        n = max(self.n_overlap, 1)
        return self.hessian * (n_eff / n) / (point_sigma * point_sigma)


def _classes(grid, p: SubmapMatchParams):
    g = np.asarray(grid)
    if g.dtype == np.int8:
        return g == OCCUPIED, g == FREE
    return g >= p.occ_threshold, g <= p.free_threshold


def _normals(pts: np.ndarray, tree: cKDTree, radius: float, k: int = 12, line_ratio: float = 0.15):
    """Unit normals of wall points by PCA over their neighbours within ``radius``; NaN at corners."""
    out = np.full(pts.shape, np.nan)
    if len(pts) < 3:
        return out
    d, idx = tree.query(pts, k=min(k, len(pts)), distance_upper_bound=radius)
    w = np.isfinite(d).astype(np.float64)
    nb = pts[np.minimum(idx, len(pts) - 1)]
    cnt = w.sum(1)
    mean = (nb * w[..., None]).sum(1) / cnt[:, None]
    c = (nb - mean[:, None]) * w[..., None]
    sxx, syy, sxy = (c[..., 0] ** 2).sum(1), (c[..., 1] ** 2).sum(1), (c[..., 0] * c[..., 1]).sum(1)
    phi = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    tr, disc = sxx + syy, np.sqrt((sxx - syy) ** 2 + 4.0 * sxy * sxy)
    good = (cnt >= 4) & (tr > 0) & (0.5 * (tr - disc) <= line_ratio * 0.5 * (tr + disc))
    out[good, 0] = -np.sin(phi[good])
    out[good, 1] = np.cos(phi[good])
    return out


def prepare(grid, meta: GridMeta, params: SubmapMatchParams | None = None, offsets=None) -> SubmapView:
    """Points, fields and masks of one submap (``grid[row, col]`` in its own frame, ``meta`` its
    GridMeta), computed once and reused for every match it takes part in.

    ``offsets`` (off_x, off_y), each (H, W): the mean offset (m) of the lidar end points that fell in
    each cell from its centre, as the tracker keeps them for its sub-cell finish (docs/slam.md). With
    them a wall point is that mean rather than the cell centre: cell centres leave about 1 cm and 0.4
    degrees of quantisation bias between two submaps whose grids are turned against each other, the
    means a few millimetres and under 0.1 degree (tests/test_submap_match.py)."""
    p = params or SubmapMatchParams()
    occ, free = _classes(grid, p)
    res = meta.resolution
    r, c = np.nonzero(occ)
    pts = np.column_stack([meta.origin_x + (c + 0.5) * res, meta.origin_y + (r + 0.5) * res])
    if offsets is not None:
        ox, oy = (np.asarray(o, dtype=np.float64) for o in offsets)
        pts += np.column_stack([ox[r, c], oy[r, c]])
    if occ.any():
        d = cv2.distanceTransform((~occ).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE) * res
    else:
        d = np.full(occ.shape, np.inf, dtype=np.float32)
    conflict = free & (d > p.conflict_m)
    pen = p.free_penalty * conflict
    fc = np.exp(-(d * d) / (2.0 * p.sigma_coarse ** 2)) - pen
    ff = np.exp(-(d * d) / (2.0 * p.sigma_fine ** 2)) - pen
    grow = int(math.ceil(p.conflict_m / res))
    known = cv2.dilate((occ | free).astype(np.uint8), np.ones((2 * grow + 1, 2 * grow + 1), np.uint8)) > 0
    # One point per coarse cell (the first in raster order): the search needs coverage, not density.
    k = max(1, int(round(p.coarse_m / res)))
    _, first = np.unique((r // k) * (occ.shape[1] // k + 1) + c // k, return_index=True)
    tree = cKDTree(pts) if len(pts) else None
    normals = _normals(pts, tree, 2.5 * res) if tree is not None else np.zeros((0, 2))
    return SubmapView(meta, occ.shape, pts, normals, pts[np.sort(first)], fc.astype(np.float32),
                      ff.astype(np.float32), known, conflict, tree)


def displacement(T1, T2, pts: np.ndarray) -> np.ndarray:
    """RMS displacement of ``pts`` between poses T1 (one pose) and T2 ((K, 3) or one pose): how far
    apart two hypotheses place B's walls. Closed form: rotation by d about the points' centroid c with
    spread s^2 moves them 4 sin^2(d/2) s^2 on top of the centroid's own shift."""
    T2 = np.atleast_2d(np.asarray(T2, dtype=np.float64))
    c = pts.mean(0)
    s2 = float(((pts - c) ** 2).sum(1).mean())
    a1 = float(T1[2])
    ca, sa = math.cos(a1), math.sin(a1)
    c1 = np.array([ca * c[0] - sa * c[1] + T1[0], sa * c[0] + ca * c[1] + T1[1]])
    c2 = np.column_stack([np.cos(T2[:, 2]) * c[0] - np.sin(T2[:, 2]) * c[1] + T2[:, 0],
                          np.sin(T2[:, 2]) * c[0] + np.cos(T2[:, 2]) * c[1] + T2[:, 1]])
    dth = T2[:, 2] - a1
    return np.sqrt(4.0 * np.sin(0.5 * dth) ** 2 * s2 + ((c2 - c1) ** 2).sum(1))


def _lookup(view: SubmapView, arr: np.ndarray, w: np.ndarray, fill=0.0):
    """``arr`` at the cells of A-frame points ``w`` (nearest cell), ``fill`` outside the grid."""
    res = view.meta.resolution
    col = np.floor((w[:, 0] - view.meta.origin_x) / res).astype(np.int64)
    row = np.floor((w[:, 1] - view.meta.origin_y) / res).astype(np.int64)
    h, wd = view.shape
    ok = (col >= 0) & (col < wd) & (row >= 0) & (row < h)
    out = np.full(len(w), fill, dtype=arr.dtype)
    out[ok] = arr[row[ok], col[ok]]
    return out


def _search(a: SubmapView, q: np.ndarray, guess, p: SubmapMatchParams):
    """Exhaustive correlative search: poses (K, 3) and their scores (K,), every candidate of the window."""
    res = a.meta.resolution
    step = max(1, int(round(p.coarse_m / res)))  # translation step in A's cells
    m = int(math.ceil(p.search_xy / (step * res)))
    offs = np.arange(-m, m + 1) * step
    # Rotation step: the 90 % farthest wall point (from B's origin, the rotation centre) moves one step.
    far = max(float(np.quantile(np.hypot(q[:, 0], q[:, 1]), 0.9)), step * res)
    dth = min(math.radians(2.0), step * res / far)
    nth = int(math.ceil(p.search_th / dth))
    thetas = guess[2] + np.arange(-nth, nth + 1) * dth
    pad = m * step + 1
    F = np.pad(a.field_coarse, pad)  # zero border: points that leave A score as unknown space
    hp, wp = F.shape
    out = np.empty((len(thetas), len(offs), len(offs)), dtype=np.float64)
    for k, th in enumerate(thetas):
        w = transform_points((guess[0], guess[1], th), q)
        col = np.floor((w[:, 0] - a.meta.origin_x) / res).astype(np.int64) + pad
        row = np.floor((w[:, 1] - a.meta.origin_y) / res).astype(np.int64) + pad
        cols = np.clip(col[:, None] + offs[None], 0, wp - 1)
        rows = np.clip(row[:, None] + offs[None], 0, hp - 1)
        out[k] = F[rows[:, :, None], cols[:, None, :]].sum(0)  # [row offset, col offset]
    out /= len(q)
    kk, iy, ix = np.meshgrid(np.arange(len(thetas)), offs, offs, indexing="ij")
    poses = np.column_stack([guess[0] + ix.ravel() * res, guess[1] + iy.ravel() * res, thetas[kk.ravel()]])
    return poses, out.ravel()


def _pick(poses, scores, pts, n: int, distinct: float):
    """Greedy non-maximum suppression: the best poses, each ``distinct`` from every pose kept."""
    order = np.argsort(-scores)
    kept: list[int] = []
    for i in order[: max(50 * n, 2000)]:
        if kept and displacement(poses[i], poses[kept], pts).min() < distinct:
            continue
        kept.append(int(i))
        if len(kept) >= n:
            break
    return kept


def _evaluate(a: SubmapView, b_pts: np.ndarray, T):
    """(score, fit, overlapping points mask) of B's wall points at T in A."""
    w = transform_points(T, b_pts)
    f = _lookup(a, a.field_fine, w, 0.0).astype(np.float64)
    inside = _lookup(a, a.known, w, False)
    score = float(f.sum()) / max(len(b_pts), 1)
    fit = float(f[inside].mean()) if inside.any() else 0.0
    return score, fit, inside


def _conflict_share(a: SubmapView, b_pts: np.ndarray, T) -> float:
    """Share of B's wall points landing in A's observed area that lie in A's conflict cells."""
    w = transform_points(T, b_pts)
    inside = _lookup(a, a.known, w, False)
    if not inside.any():
        return 1.0
    return float(_lookup(a, a.conflict, w[inside], False).mean())


def _hessian(b: SubmapView, T, mask):
    """Point-to-line normal matrix of B's wall points (``mask``) at T, normals rotated into A."""
    ok = mask & np.isfinite(b.normals[:, 0])
    c, s = math.cos(T[2]), math.sin(T[2])
    px, py = b.pts[ok, 0], b.pts[ok, 1]
    nx = c * b.normals[ok, 0] - s * b.normals[ok, 1]
    ny = s * b.normals[ok, 0] + c * b.normals[ok, 1]
    rx, ry = c * px - s * py, s * px + c * py
    J = np.column_stack([nx, ny, rx * ny - ry * nx])
    return J.T @ J, int(ok.sum())


def match(a: SubmapView, b: SubmapView, guess, params: SubmapMatchParams | None = None) -> SubmapMatch:
    """Verify a loop closure: B's frame in A's frame near ``guess`` (x, y, theta), searched, refined
    and gated (module docstring)."""
    p = params or SubmapMatchParams()
    guess = (float(guess[0]), float(guess[1]), float(guess[2]))
    ra, rb = a.meta.resolution, b.meta.resolution
    if len(a.pts) * ra < p.min_wall_m or len(b.pts) * rb < p.min_wall_m:
        return SubmapMatch(False, "few_points", guess)
    bp = b.pts if len(b.pts) <= p.max_points else b.pts[:: int(math.ceil(len(b.pts) / p.max_points))]
    poses, scores = _search(a, b.coarse_pts, guess, p)
    kept = _pick(poses, scores, b.coarse_pts, p.n_candidates, p.distinct_m)
    cands = []  # (score, T)
    for i in kept:
        T0 = tuple(poses[i])
        T1 = icp(T0, bp, a.tree, a.pts, ra, gates=p.icp_gates, max_points=p.max_points)
        best = max(((_evaluate(a, bp, T)[0], T) for T in (T0, T1)
                    if displacement(T0, T, bp)[0] <= 2.0 * p.coarse_m + 1e-9), key=lambda x: x[0])
        cands.append(best)
    cands.sort(key=lambda x: -x[0])
    if not cands or cands[0][0] <= 0.0:
        return SubmapMatch(False, "no_candidate", guess)
    score, T = cands[0]
    T = (float(T[0]), float(T[1]), wrap_angle(float(T[2])))
    _, fit, inside = _evaluate(a, bp, T)
    overlap_m = float(inside.sum()) * rb * len(b.pts) / len(bp)
    # Refined candidates that converged onto the best are the same hypothesis (half the suppression
    # distance: a shoulder ICP pulled most of the way in is the peak). The rival is the distinct one that
    # fits the shared wall best, among those sharing at least half as much wall: the fit, not the score,
    # because a shift along a corridor loses overlap at the ends and so scores lower, yet explains what
    # it shares as well as the best does.
    rival_fit, rival_score, rival_T = 0.0, 0.0, None
    for s, R in cands[1:]:
        if displacement(T, R, bp)[0] < 0.5 * p.distinct_m:
            continue
        _, f, ins = _evaluate(a, bp, R)
        if ins.sum() >= 0.5 * inside.sum() and f > rival_fit:
            rival_fit, rival_score, rival_T = f, s, tuple(float(v) for v in R)
    # Both ways: B's walls in A's free space, and A's walls in B's free space.
    Tinv = relative(T, (0.0, 0.0, 0.0))
    ap = a.pts if len(a.pts) <= p.max_points else a.pts[:: int(math.ceil(len(a.pts) / p.max_points))]
    conflict = max(_conflict_share(a, bp, T), _conflict_share(b, ap, Tinv))
    H, n_in = _hessian(b, T, _lookup(a, a.known, transform_points(T, b.pts), False))
    out = SubmapMatch(False, "ok", T, score, fit, overlap_m, conflict, rival_T, rival_score, rival_fit, H, n_in)
    if overlap_m < p.min_overlap_m or inside.mean() < p.min_overlap_frac:
        out.reason = "small_overlap"
    elif fit < p.min_fit:
        out.reason = "low_fit"
    elif conflict > p.max_conflict:
        out.reason = "conflict"
    elif rival_fit > p.max_rival_ratio * fit:
        out.reason = "ambiguous"
    else:
        out.accepted = True
    return out


def match_submaps(grid_a, meta_a: GridMeta, grid_b, meta_b: GridMeta, guess,
                  params: SubmapMatchParams | None = None, offsets_a=None, offsets_b=None) -> SubmapMatch:
    """``match`` of two grids, each prepared here (use ``prepare`` once per submap to match it often);
    ``offsets_a`` / ``offsets_b``: the sub-cell end-point means of ``prepare``."""
    p = params or SubmapMatchParams()
    return match(prepare(grid_a, meta_a, p, offsets_a), prepare(grid_b, meta_b, p, offsets_b), guess, p)
