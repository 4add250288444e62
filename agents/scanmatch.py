"""Scan-to-map matching: correlative search on a max-pooled likelihood pyramid, then Gauss-Newton.

Method (docs/slam.md):

1. ``likelihood_field``: ``exp(-d^2 / 2 sigma^2)`` of the distance ``d`` to the nearest occupied cell
   (the likelihood-field sensor model), on the map's own cells.
2. ``build_pyramid``: level ``l`` holds, at each cell, the max of level 0 over the ``2^l x 2^l`` block
   whose lower-left cell it is, so a level-``l`` score bounds the score of every finer translation in
   that block (Olson 2009, "Real-time correlative scan matching").
3. ``match``: every rotation in the window is scored at the coarsest level over all block translations;
   the best candidates are split level by level down to single cells (coarse-to-fine search, beam of
   the best ``beam`` candidates per level), then the pose is refined by Gauss-Newton on the bilinearly
   interpolated field (Kohlbrecher et al. 2011, Hector SLAM).
4. A quality gate rejects the match (``accepted=False`` with a ``reason``) when there are too few
   points, when the score is low, or when the geometry is degenerate (a corridor: the scan's surface
   normals leave one direction unconstrained). For the degenerate case ``constrained_pose`` holds the
   prior corrected only along the well-constrained directions.
5. ``jump_support``: a correction of 1.5 cm or more that is no better a fit than the prior's position
   along it (a likelihood-ratio test on ``robust_cost``) keeps that position (``jump_refused``).

All functions are pure; grids follow docs/design.md (``field[row, col]``, row = y, cell (0, 0) lower-left).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from mapcore.grid import OCCUPIED, GridMeta

__all__ = [
    "MatchParams",
    "MatchResult",
    "likelihood_field",
    "directional_fields",
    "face_masks",
    "Surfels",
    "surfel_model",
    "refine",
    "robust_cost",
    "jump_support",
    "WeakFusion",
    "fuse_weak",
    "beam_quadrant",
    "point_layers",
    "build_pyramid",
    "scan_points",
    "scan_normals",
    "match",
]


@dataclass(frozen=True)
class MatchParams:
    """Tuning of ``match``; the defaults are the ones docs/slam.md reports figures for."""

    n_levels: int = 3  # pyramid levels used by the search: blocks of 1, 2, 4 cells
    beam: int = 24  # candidates kept per level of the coarse-to-fine search
    coarse_points: int = 120  # points used by the correlative search (GN uses all)
    gn_iters: int = 10  # Gauss-Newton on the bilinear field (before the sub-cell finish only if gn_before_refine)
    gn_before_refine: bool = True  # with a sub-cell model: False starts its finish from the search's cell
    gn_degenerate: bool = True  # the same for the re-solve in a degenerate match's constrained subspace
    min_points: int = 40  # gate: fewer valid points than this -> "few_points"
    min_score: float = 0.35  # gate: mean field value at the refined pose below this -> "low_score"
    inlier_field: float = 0.3  # a point is an inlier when the field at it is at least this
    degen_ratio: float = 0.18  # gate: smallest / largest eigenvalue of the normal matrix below this
    min_constraint: float = 6.0  # gate: smallest eigenvalue (in "points fully constraining") below this
    range_sigma: float = 0.02  # m, per-point residual std for the reported covariance
    refine_iters: int = 8  # point-to-line iterations on the sub-cell model (only with ``surfels``)
    refine_lines_only: bool = False  # sub-cell finish on line elements only (no corner/end points)
    refine_point_max_m: float | None = 0.05  # sub-cell finish: pair points with corner elements only this close
    refine_max_m: float = 0.07  # sub-cell finish: points farther than this from every element are unmapped objects
    refine_huber_m: float = 0.02  # sub-cell finish: Huber width of the point-to-line residuals
    refine_anchor: float = 0.0  # sub-cell finish: weight tying it to its start ("points"; refine())
    degenerate_full_heading: bool = False  # degenerate: heading of the full solve, not re-solved in the subspace
    corner_lines: bool = False  # sub-cell model: corners as the two faces' lines (surfel_model)
    # Jump support (``jump_support``): a translation correction of at least jump_min_m must lower the robust
    # point-to-line cost by jump_min_support ("points at the Huber width") against the best pose that keeps
    # the prior along the correction; otherwise the prior's position along it is kept. 0 turns it off.
    jump_min_m: float = 0.015
    jump_min_support: float = 50.0


@dataclass
class MatchResult:
    """Outcome of ``match``.

    pose: refined full 3-DOF pose (x, y, theta). score: mean likelihood-field value (0..1) of the
    scan points at ``pose``. hessian: Gauss-Newton normal matrix of the point-to-line residuals at
    ``pose`` (3x3, order x, y, theta). covariance: ``range_sigma^2 * inverse(hessian)``, inf where
    singular. n_points: valid scan points. accepted / reason: the gate ("ok", "few_points", "no_map",
    "low_score", "degenerate"). constrained_pose: the prior moved only along well-constrained
    directions (equal to ``pose`` when accepted, to the prior for the other rejections).
    """

    pose: tuple
    score: float
    hessian: np.ndarray
    covariance: np.ndarray
    n_points: int
    accepted: bool
    reason: str
    constrained_pose: tuple
    prior: tuple = (0.0, 0.0, 0.0)
    inliers: int = 0
    eig_ratio: float = 0.0
    free_dirs: np.ndarray = field(default_factory=lambda: np.zeros((3, 0)))
    support: float = math.inf  # jump support of the correction (``jump_support``); inf when not tested
    jump_refused: bool = False  # the correction lacked support: pose / constrained_pose keep the prior along it
    proposed: tuple | None = None  # the correction the support test judged (before a refusal); None if untested


# ------------------------------------------------------------------ fields

def likelihood_field(grid: np.ndarray, resolution: float, sigma_m: float = 0.05,
                     occ_threshold: float = 0.6) -> np.ndarray:
    """Likelihood field ``exp(-d^2 / (2 sigma^2))`` (float32) of a log-odds or ternary grid.

    ``d`` is the Euclidean distance (m) from each cell centre to the nearest occupied cell centre;
    occupied means ``== 100`` for an int8 ternary grid and ``>= occ_threshold`` for a float log-odds
    grid. With no occupied cell the field is all zero.
    """
    grid = np.asarray(grid)
    occ = grid == OCCUPIED if grid.dtype == np.int8 else grid >= occ_threshold
    if not occ.any():
        return np.zeros(grid.shape, dtype=np.float32)
    # cv2 measures the distance of non-zero pixels to the nearest zero one: occupied cells are zeros.
    d = cv2.distanceTransform((~occ).astype(np.uint8), cv2.DIST_L2, cv2.DIST_MASK_PRECISE)
    d *= float(resolution)
    out = np.exp(d * d * (-0.5 / (sigma_m * sigma_m)))
    return out.astype(np.float32, copy=False)


def face_masks(grid: np.ndarray, occ_threshold: float = 0.6, free_threshold: float = -0.35,
               reach: int = 2) -> np.ndarray:
    """Occupied cells per quadrant of beam direction (4, H, W) bool, as used by ``directional_fields``.

    An occupied cell is a face with outward normal +x, -x, +y or -y when a free cell lies within ``reach``
    cells on that side. Quadrant q of beam direction (sign x, sign y) = (+,+), (-,+), (-,-), (+,-) only
    sees faces a beam of that direction can hit from free space: normal -x or -y for (+,+), and so on.
    """
    grid = np.asarray(grid)
    if grid.dtype == np.int8:
        occ, free = grid == OCCUPIED, grid == 0
    else:
        occ, free = grid >= occ_threshold, grid <= free_threshold
    near = []
    for ax, sgn in ((1, 1), (1, -1), (0, 1), (0, -1)):  # +x, -x, +y, -y (axis 1 = cols = x)
        m = np.zeros_like(free)
        for k in range(1, reach + 1):
            sh = np.roll(free, -sgn * k, axis=ax)  # sh[r, c] = free at k cells towards the face normal
            if sgn > 0:
                (sh[:, -k:] if ax == 1 else sh[-k:, :])[...] = False
            else:
                (sh[:, :k] if ax == 1 else sh[:k, :])[...] = False
            m |= sh
        near.append(occ & m)
    px, mx, py, my = near
    # Quadrant q: the faces whose normal points against the beam (beam (+,+) hits faces facing -x or -y).
    return np.stack([mx | my, px | my, px | py, mx | py])


def directional_fields(grid: np.ndarray, resolution: float, sigma_m: float = 0.05, occ_threshold: float = 0.6,
                       free_threshold: float = -0.35, reach: int = 2, faces: np.ndarray | None = None) -> np.ndarray:
    """Four side-aware likelihood fields (4, H, W), one per quadrant of beam direction.

    A thin wall seen so far from one side must not attract the points of its other side (they lie a
    wall's thickness away, and would pull the pose through the wall when a robot passes a doorway).
    ``face_masks`` says which occupied cells each quadrant can see (pass ``faces`` when already computed).
    """
    if faces is None:
        faces = face_masks(grid, occ_threshold, free_threshold, reach)
    out = np.empty(faces.shape, dtype=np.float32)
    for q, f in enumerate(faces):
        out[q] = likelihood_field(f.astype(np.int8) * OCCUPIED, resolution, sigma_m)
    return out


@dataclass
class Surfels:
    """Sub-cell wall model of a map window for the final point-to-line refinement (``refine``).

    The occupancy grid only says which 5 cm cell a wall passes through; a wall a few degrees off the
    grid axes becomes a staircase, and matching against the staircase pulls the heading toward the grid
    axes. Each occupied cell here carries the mean of the lidar end points that fell into it (sub-cell
    position) and the normal of the line through its neighbours' means. ``nearest[l, r, c]`` is the
    element nearest to cell (r, c) in layer l (-1: none within reach); ``mx, my`` the element means
    (m, in the grid's frame), ``nx, ny`` their unit normals (NaN at corners and clutter: point element).
    """

    nearest: np.ndarray
    mx: np.ndarray
    my: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    meta: GridMeta
    # Corner elements as two lines (``surfel_model(corner_lines=True)``): the second face's normal and a
    # point on it; NaN where the element has one line or none.
    nx2: np.ndarray | None = None
    ny2: np.ndarray | None = None
    mx2: np.ndarray | None = None
    my2: np.ndarray | None = None
    # The side of free space next to each element (``surfel_model(free=...)``): the unit mean offset of
    # the free cells around it, (0, 0) where they surround it. A point pairs only with an element whose
    # free side its beam comes from (``_nearest_elements``); None: no such check.
    fx: np.ndarray | None = None
    fy: np.ndarray | None = None


def surfel_model(masks: np.ndarray, off_x: np.ndarray, off_y: np.ndarray, meta: GridMeta, half: int = 2,
                 line_ratio: float = 0.15, reach_cells: float = 4.0, corner_lines: bool = False,
                 free: np.ndarray | None = None) -> Surfels:
    """``Surfels`` of a window: ``masks`` (L, H, W) bool occupied cells per layer (``face_masks`` or the
    occupied cells as one layer), ``off_x, off_y`` (H, W) the mean end-point offset from each cell centre
    (m). Normals come from the element means in the (2 half + 1)^2 neighbourhood of the same layer.

    ``corner_lines``: an element without a line through its neighbourhood is modelled by the faces near
    it (``_corner_lines``): a corner by the two faces' lines (a point is measured against the nearer),
    a wall's end by its wall's line, a lone cell not at all. The mean of the end points in such a cell
    moves with the directions it was seen from, and drags a robot moving past it back; the faces'
    lines do not (docs/slam.md, session 4).

    ``free`` (H, W) bool, the free cells of the window: each element also gets the side of free space
    next to it (``Surfels.fx, fy``), so that a point is paired only with a face its beam can reach. The
    four beam-quadrant layers do that exactly for walls along the grid axes, but a wall at 45 degrees to
    them has free neighbours on two sides, and a beam grazing its far face then pairs with the face seen
    from the other side, a wall's thickness away (docs/slam.md, session 8)."""
    masks = np.asarray(masks, dtype=bool)
    if masks.ndim == 2:
        masks = masks[None]
    nl, h, w = masks.shape
    res = meta.resolution
    nearest = np.full((nl, h, w), -1, dtype=np.int32)
    mxs, mys, nxs, nys = [], [], [], []
    sec = ([], [], [], [])  # nx2, ny2, mx2, my2 with corner_lines
    fxs, fys = [], []  # free side, with free
    base = 0
    offs = [(dr, dc) for dr in range(-half, half + 1) for dc in range(-half, half + 1)]
    for q in range(nl):
        m = masks[q]
        flat = np.flatnonzero(m.ravel())
        k = flat.size
        if k == 0:
            continue
        r, c = np.divmod(flat, w)
        ox, oy = off_x[r, c].astype(np.float64), off_y[r, c].astype(np.float64)
        # Neighbour means relative to this element's cell centre: moments of the local patch.
        s0 = np.zeros(k)
        sx = np.zeros(k)
        sy = np.zeros(k)
        sxx = np.zeros(k)
        sxy = np.zeros(k)
        syy = np.zeros(k)
        for dr, dc in offs:
            rr, cc = r + dr, c + dc
            ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            rr, cc = np.where(ok, rr, 0), np.where(ok, cc, 0)
            ok &= m[rr, cc]
            px = np.where(ok, dc * res + off_x[rr, cc], 0.0)
            py = np.where(ok, dr * res + off_y[rr, cc], 0.0)
            s0 += ok
            sx += px
            sy += py
            sxx += px * px
            sxy += px * py
            syy += py * py
        mean_x, mean_y = sx / s0, sy / s0
        cxx = sxx / s0 - mean_x * mean_x
        cxy = sxy / s0 - mean_x * mean_y
        cyy = syy / s0 - mean_y * mean_y
        phi = 0.5 * np.arctan2(2.0 * cxy, cxx - cyy)  # direction of the line
        tr = cxx + cyy
        disc = np.sqrt((cxx - cyy) ** 2 + 4.0 * cxy * cxy)
        lmin, lmax = 0.5 * (tr - disc), 0.5 * (tr + disc)
        line = (s0 >= 3) & (lmax > 0) & (lmin <= line_ratio * lmax)
        nx = np.where(line, -np.sin(phi), np.nan)
        ny = np.where(line, np.cos(phi), np.nan)
        ex_ = meta.origin_x + (c + 0.5) * res + ox
        ey_ = meta.origin_y + (r + 0.5) * res + oy
        if corner_lines:
            nx, ny, l2 = _corner_lines(r, c, h, w, ex_, ey_, nx, ny, 2 * half)
            for lst, v in zip(sec, l2):
                lst.append(v)
        mxs.append(ex_)
        mys.append(ey_)
        nxs.append(nx)
        nys.append(ny)
        if free is not None:
            fxs.append(np.zeros(k))
            fys.append(np.zeros(k))
            for dr in (-1, 0, 1):
                for dc in (-1, 0, 1):
                    rr, cc = r + dr, c + dc
                    ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
                    ok &= free[np.where(ok, rr, 0), np.where(ok, cc, 0)]
                    fxs[-1] += ok * dc
                    fys[-1] += ok * dr
            norm = np.hypot(fxs[-1], fys[-1])
            side = norm >= 1.0  # free space on one side (a thin wall seen from both: no side)
            fxs[-1] = np.where(side, fxs[-1] / np.maximum(norm, 1e-9), 0.0)
            fys[-1] = np.where(side, fys[-1] / np.maximum(norm, 1e-9), 0.0)
        # Nearest element of every cell: labels of the distance transform (raster order of the zeros).
        d, lab = cv2.distanceTransformWithLabels((~m).astype(np.uint8), cv2.DIST_L2, 5,
                                                 labelType=cv2.DIST_LABEL_PIXEL)
        nearest[q] = np.where(d <= reach_cells, lab - 1 + base, -1)
        base += k
    cat = (lambda a: np.concatenate(a) if a else np.zeros(0))
    extra = tuple(cat(a) for a in sec) if corner_lines else (None, None, None, None)
    sides = (cat(fxs), cat(fys)) if free is not None else (None, None)
    return Surfels(nearest, cat(mxs), cat(mys), cat(nxs), cat(nys), meta, *extra, *sides)


def _corner_lines(r, c, h, w, ex, ey, nx, ny, half):
    """For each element without a line, from its neighbouring line elements (normals more than 30
    degrees apart make two faces): a corner becomes its two faces' lines, as (normal, point) of the
    first (which replaces the element's NaN normal and mean) and of the second; the end of a wall
    becomes its wall's line; an element with no face near is dropped (mean NaN: never paired)."""
    k = r.size
    idx = np.full((h, w), -1, dtype=np.int64)
    idx[r, c] = np.arange(k)
    out_nx, out_ny = nx.copy(), ny.copy()
    n2x, n2y, p2x, p2y = (np.full(k, np.nan) for _ in range(4))
    for e in np.flatnonzero(~np.isfinite(nx)):
        r0, r1 = max(0, r[e] - half), min(h, r[e] + half + 1)
        c0, c1 = max(0, c[e] - half), min(w, c[e] + half + 1)
        nb = idx[r0:r1, c0:c1].ravel()
        nb = nb[(nb >= 0) & np.isfinite(nx[np.maximum(nb, 0)])]
        if nb.size < 1:
            # No face near: a lone cell (clutter, a far grazing hit). Its mean is wherever this beam
            # happened to land, and a point paired with it would be pulled along the wall.
            ex[e] = np.nan
            continue
        N = np.column_stack([nx[nb], ny[nb]])
        P = np.column_stack([ex[nb], ey[nb]])
        # The two faces: the pair of neighbours whose normals differ most (those farthest from the bend
        # a corner puts into its neighbours' fits).
        cosines = np.abs(N @ N.T)
        i, j = np.unravel_index(int(np.argmin(cosines)), cosines.shape)
        a = N[i]
        if cosines[i, j] >= math.cos(math.radians(30.0)):
            # One face: the end of a wall. Where the hits stop moves with the viewpoint, so the end
            # constrains only across its wall.
            g = N * np.sign(N @ a)[:, None]
            n = g.mean(axis=0)
            n /= max(np.linalg.norm(n), 1e-12)
            out_nx[e], out_ny[e] = n
            ex[e], ey[e] = P.mean(axis=0)
            continue
        # Each neighbour goes to the face whose extreme normal it is nearer; each face's line is then
        # fitted to its elements' positions (their normals are bent by the corner itself).
        same = np.abs(N @ a) >= np.abs(N @ N[j])
        lines = []
        for grp in (same, ~same):
            q = P[grp]
            n = N[grp][0]
            if len(q) >= 2:
                d = q - q.mean(axis=0)
                _, _, vt = np.linalg.svd(d, full_matrices=False)
                n = np.array([-vt[0, 1], vt[0, 0]])
            lines.append((n, q.mean(axis=0)))
        (na, pa), (nb2, pb) = lines
        out_nx[e], out_ny[e] = na
        n2x[e], n2y[e] = nb2
        p2x[e], p2y[e] = pb
        # The first line through its own neighbours' mean: the element's mean is the viewpoint-dependent
        # part, so the line's offset comes from the faces.
        ex[e], ey[e] = pa
    return out_nx, out_ny, (n2x, n2y, p2x, p2y)


def _nearest_elements(s: Surfels, pts, layer, pose):
    """Robot-frame ``pts`` at ``pose``: their rotated offsets (rx, ry), map positions (qx, qy), and the
    element nearest to each point's cell in its layer (-1: none, or off the window)."""
    meta = s.meta
    inv = 1.0 / meta.resolution
    _, h, w = s.nearest.shape
    x, y, th = (float(v) for v in pose)
    c, sn = math.cos(th), math.sin(th)
    px, py = pts[:, 0], pts[:, 1]
    rx = c * px - sn * py
    ry = sn * px + c * py
    qx, qy = x + rx, y + ry
    col = np.floor((qx - meta.origin_x) * inv).astype(np.int64)
    row = np.floor((qy - meta.origin_y) * inv).astype(np.int64)
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    k = np.where(inside, s.nearest.ravel()[np.where(inside, layer * (h * w) + row * w + col, 0)], -1)
    if s.fx is not None:
        # The beam (rx, ry) must arrive from the element's free side.
        kk = np.maximum(k, 0)
        k = np.where(rx * s.fx[kk] + ry * s.fy[kk] > 0.0, -1, k)
    return rx, ry, qx, qy, k


def refine(s: Surfels, pts, layer, pose, iters: int = 8, basis: np.ndarray | None = None, huber: float = 0.02,
           max_dist: float = 0.1, lines_only: bool = False, point_max_dist: float | None = None,
           anchor: float = 0.0):
    """Point-to-line Gauss-Newton (ICP) of robot-frame ``pts`` against the sub-cell elements of ``s``.

    Each point is paired with the element nearest to the cell it falls in (layer ``layer[i]``); the
    residual is its distance to the element's line (to its mean for point elements). Huber weights and
    a ``max_dist`` cut make it robust to unmapped objects. ``basis`` (3 x k) restricts the update to
    its column span. ``lines_only`` drops the point elements: the end of a mapped wall whose continuation
    is not mapped yet is a point element that drags the points of the continuation back along the wall.
    ``point_max_dist`` keeps the point elements but pairs a point with one only that close (a corner the
    point really hit), instead of ``max_dist``.
    ``anchor`` (in "points fully constraining") ties the solution to the start pose, as the translation
    and rotation weights of Cartographer's Ceres scan matcher tie it to the correlative estimate: a
    direction the scan constrains well barely notices it, a weak one stays where the search put it
    instead of sliding along the wall (the rotation is weighted by the points' rms range squared).
    Returns (pose, number of points used, information): the information is the
    Huber-weighted normal matrix J^T W J (k x k, in the basis' coordinates) of the last iteration, in
    "points fully constraining" (zero when nothing was paired).
    """
    meta = s.meta
    x, y, th = (float(v) for v in pose)
    px, py = pts[:, 0], pts[:, 1]
    used = 0
    k_dim = 3 if basis is None else basis.shape[1]
    info = np.zeros((k_dim, k_dim))
    start = np.array([x, y, th])
    if anchor > 0.0:
        L2 = max(float(np.mean(px * px + py * py)), 0.01)
        Wa = anchor * np.diag([1.0, 1.0, L2])
        if basis is not None:
            Wa_b = basis.T @ Wa @ basis
    for _ in range(iters):
        rx, ry, qx, qy, k = _nearest_elements(s, pts, layer, (x, y, th))
        ok = k >= 0
        if not ok.any():
            break
        k = k[ok]
        vx, vy = qx[ok] - s.mx[k], qy[ok] - s.my[k]
        near = vx * vx + vy * vy <= max_dist * max_dist
        if near.sum() < 10:
            break
        k, vx, vy = k[near], vx[near], vy[near]
        ax, ay = rx[ok][near], ry[ok][near]
        nx, ny = s.nx[k], s.ny[k]
        if s.nx2 is not None:
            two = np.isfinite(s.nx2[k])
            if two.any():
                qxn, qyn = vx + s.mx[k], vy + s.my[k]
                vx2, vy2 = qxn - s.mx2[k], qyn - s.my2[k]
                r1 = nx * vx + ny * vy
                r2 = s.nx2[k] * vx2 + s.ny2[k] * vy2
                use2 = two & (np.abs(r2) < np.abs(r1))
                nx, ny = np.where(use2, s.nx2[k], nx), np.where(use2, s.ny2[k], ny)
                vx, vy = np.where(use2, vx2, vx), np.where(use2, vy2, vy)
        ln = np.isfinite(nx)
        # Line elements: one residual along the normal. Point elements: x and y residuals.
        pn = np.zeros_like(ln) if lines_only else ~ln
        if point_max_dist is not None and not lines_only:
            pn &= vx * vx + vy * vy <= point_max_dist * point_max_dist
            keep = ln | pn
            vx, vy, nx, ny, ln, pn, ax, ay = (a[keep] for a in (vx, vy, nx, ny, ln, pn, ax, ay))
        J = np.concatenate([
            np.column_stack([nx[ln], ny[ln], -nx[ln] * ay[ln] + ny[ln] * ax[ln]]),
            np.column_stack([np.ones(pn.sum()), np.zeros(pn.sum()), -ay[pn]]),
            np.column_stack([np.zeros(pn.sum()), np.ones(pn.sum()), ax[pn]]),
        ])
        r = np.concatenate([nx[ln] * vx[ln] + ny[ln] * vy[ln], vx[pn], vy[pn]])
        a = np.abs(r)
        wt = np.where(a <= huber, 1.0, huber / np.maximum(a, 1e-12))
        if basis is not None:
            J = J @ basis
        Jw = J * wt[:, None]
        H = Jw.T @ J
        info = H.copy()
        g = -(Jw.T @ r)
        if anchor > 0.0:
            d = Wa @ (np.array([x, y, th]) - start)
            if basis is None:
                H, g = H + Wa, g - d
            else:
                H, g = H + Wa_b, g - basis.T @ d
        sx, sy, st, n = _clipped_step(H, g, basis, 1e-4, meta.resolution, 0.03)
        x, y, th = x + sx, y + sy, th + st
        used = int(near.sum())
        if n < 2e-4 and abs(st) < 2e-4:
            break
    return (x, y, th), used, info


def robust_cost(s: Surfels, pts, layer, pose, huber: float = 0.02, max_dist: float = 0.07,
                point_max_dist: float | None = 0.05, lines_only: bool = False) -> float:
    """The robust point-to-line cost that ``refine`` descends, as a number comparable between poses.

    Each point pairs as in ``refine`` (the element nearest to its cell in its layer; a line element within
    ``max_dist``, a point element within ``point_max_dist``, none with ``lines_only``) and costs the Huber
    loss of its residual; a point that pairs with nothing costs the loss at ``max_dist``, so that leaving
    the map is not a gain.
    Returns the sum over points divided by ``huber``^2: "points at the Huber width" (a point at residual
    ``huber`` costs 0.5).
    """
    _, _, qx, qy, k = _nearest_elements(s, pts, layer, pose)
    r = np.full(len(pts), float(max_dist))
    ok = k >= 0
    kk = k[ok]
    vx, vy = qx[ok] - s.mx[kk], qy[ok] - s.my[kk]
    dist = np.hypot(vx, vy)
    line = np.isfinite(s.nx[kk])
    d = np.where(line, np.abs(s.nx[kk] * vx + s.ny[kk] * vy), dist)
    if s.nx2 is not None:
        two = np.isfinite(s.nx2[kk])
        d2 = np.abs(s.nx2[kk] * (qx[ok] - s.mx2[kk]) + s.ny2[kk] * (qy[ok] - s.my2[kk]))
        d = np.where(two, np.minimum(d, np.where(np.isfinite(d2), d2, np.inf)), d)
    point_reach = -1.0 if lines_only else (max_dist if point_max_dist is None else point_max_dist)
    reach = np.where(line, max_dist, point_reach)
    r[ok] = np.where(dist <= reach, d, max_dist)
    rho = np.where(r <= huber, 0.5 * r * r, huber * (r - 0.5 * huber))
    return float(rho.sum()) / (huber * huber)


def _pinned(s: Surfels, pts, layer, pose, along: float, u, p: "MatchParams"):
    """``refine`` from ``pose`` moved back by ``along`` on the unit direction ``u``, with the translation
    along ``u`` held there (the perpendicular translation and the heading free)."""
    basis = np.array([[-u[1], 0.0], [u[0], 0.0], [0.0, 1.0]])
    start = (pose[0] - along * u[0], pose[1] - along * u[1], pose[2])
    pinned, _, _ = refine(s, pts, layer, start, p.refine_iters, basis=basis, huber=p.refine_huber_m,
                          max_dist=p.refine_max_m, lines_only=p.refine_lines_only,
                          point_max_dist=p.refine_point_max_m)
    return (pinned[0], pinned[1], _wrap(pinned[2]))


def jump_support(s: Surfels, pts, layer, pose, prior, p: "MatchParams | None" = None, anchor=None):
    """Does the map support moving the estimate from ``prior`` to ``pose``? (docs/slam.md, session 6)

    Along a weakly constrained direction the point-to-line finish can jump several centimetres on
    millimetre map errors, and such a jump is not a better fit than staying put: on the office runs most
    wrong jumps of 1.5 cm or more lower the robust cost by less than 10 "points" (or raise it) against
    the best pose that keeps the prior's position along the jump, while the snaps that bring a drifted
    robot back lower it by 12 to 170. This is a likelihood-ratio test of the correction's direction u:
    ``refine`` re-solves the pose with the translation along u pinned at the prior's (the perpendicular
    translation and the heading free), and the support is ``robust_cost`` there minus at ``pose``. The
    default threshold (``MatchParams.jump_min_support``, 50) was chosen in closed loop: 30 over six runs
    in session 6, 50 in session 7 (sixteen runs: the same map quality, better ATE tails).

    ``anchor`` (session 8): when this scan's correction is shorter than ``p.jump_min_m``, the correction
    from ``anchor`` (the pose dead-reckoned from a few scans back) is tested instead, so that a slide made
    of small steps is judged as one jump. Refused, it keeps the prior along the slide: this scan adds
    nothing to it, and what earlier scans added stays (undoing it would make the estimate jump back).

    Returns ``(pose_to_use, support)``: ``pose`` itself when the translation correction is shorter than
    ``p.jump_min_m`` (support inf) or well supported, else the pinned pose.
    """
    p = p or MatchParams()
    if p.jump_min_support <= 0.0:
        return tuple(pose), math.inf
    d = np.array(pose[:2], dtype=np.float64) - np.array(prior[:2], dtype=np.float64)
    n = float(np.hypot(d[0], d[1]))
    ref = prior
    if n < p.jump_min_m and anchor is not None:
        ref = anchor
        d = np.array(pose[:2], dtype=np.float64) - np.array(anchor[:2], dtype=np.float64)
        n = float(np.hypot(d[0], d[1]))
    if n < p.jump_min_m:
        return tuple(pose), math.inf
    u = d / n
    pinned = _pinned(s, pts, layer, pose, n, u, p)
    kw = dict(huber=p.refine_huber_m, max_dist=p.refine_max_m, point_max_dist=p.refine_point_max_m,
              lines_only=p.refine_lines_only)
    support = robust_cost(s, pts, layer, pinned, **kw) - robust_cost(s, pts, layer, pose, **kw)
    if support >= p.jump_min_support:
        return tuple(pose), support
    if ref is prior:
        return pinned, support
    step = float(np.dot(np.array(pose[:2]) - np.array(prior[:2], dtype=np.float64), u))
    if step <= 0.0:
        return tuple(pose), support  # this scan moves back against the slide: nothing to refuse
    return _pinned(s, pts, layer, pose, step, u, p), support


@dataclass
class WeakFusion:
    """Outcome of ``fuse_weak`` along one weak direction: the ICP measurement ``z`` (m along
    ``direction``), its variance ``r_var``, the prior and posterior variances, and whether it was used
    (``used``) or refused as an outlier (``outlier``)."""

    direction: tuple
    z: float
    r_var: float
    prior_var: float
    post_var: float
    used: bool
    outlier: bool


def fuse_weak(surfels: Surfels, pts, pose, direction, prior_var: float, sigma_m: float = 0.02,
              floor_m: float = 0.02, gate: float = 3.0, iters: int = 8, min_info: float = 1.0):
    """Information-weighted correction of ``pose`` along one weak translation ``direction`` (unit (dx, dy)).

    The degeneracy gate of ``match`` keeps the odometry along the weak direction of a corridor. That
    direction is weak, not empty: door jambs and wall ends still say something. A Kalman update weighs
    it against the odometry: point-to-line ICP (``refine``) restricted to ``direction`` and started at
    ``pose`` gives a measurement ``z`` with information ``lam`` (points fully constraining); its variance
    is ``max(sigma_m^2 / lam, floor_m^2)`` (the floor because neighbouring points of one jamb are not
    independent); the pose moves by ``K z`` with ``K = P / (P + R)``, unless ``|z|`` exceeds ``gate``
    standard deviations of ``P + R`` (an aliased pairing, refused) or ``lam < min_info`` (nothing seen).
    Returns (pose, WeakFusion).
    """
    pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
    d = np.array([float(direction[0]), float(direction[1]), 0.0])
    d /= max(np.linalg.norm(d), 1e-12)
    x, y, th = (float(v) for v in pose)
    layer = point_layers(pts, th, surfels.nearest.shape[0])
    # Full 3-DOF ICP, then read the weak component: restricting the ICP to the weak direction would let
    # nearly parallel walls turn a small residual across the corridor into a large move along it.
    B = np.column_stack([d, [-d[1], d[0], 0.0], [0.0, 0.0, 1.0]])
    moved, _, info = refine(surfels, pts, layer, (x, y, th), iters, basis=B, lines_only=True)
    # Information along d with the other two directions free (Schur complement).
    lam = 0.0
    if info.shape == (3, 3) and info[0, 0] > 0.0:
        rest = info[1:, 1:] + 1e-9 * np.eye(2)
        lam = float(info[0, 0] - info[0, 1:] @ np.linalg.solve(rest, info[1:, 0]))
    z = (moved[0] - x) * d[0] + (moved[1] - y) * d[1]
    P = max(float(prior_var), 0.0)
    R = max(sigma_m * sigma_m / max(lam, 1e-9), floor_m * floor_m)
    out = WeakFusion((float(d[0]), float(d[1])), float(z), R, P, P, False, False)
    if lam < min_info or P <= 0.0:
        return (x, y, th), out
    if abs(z) > gate * math.sqrt(P + R):
        out.outlier = True
        return (x, y, th), out
    K = P / (P + R)
    out.used, out.post_var = True, (1.0 - K) * P
    return (x + K * z * d[0], y + K * z * d[1], th), out


def _clipped_step(H: np.ndarray, g: np.ndarray, basis, damping: float, max_m: float, max_rad: float):
    """Gauss-Newton step ``H^-1 g`` (in the span of ``basis`` when given) as (dx, dy, dtheta, |dx, dy|)
    before clipping. Small Levenberg damping (``damping`` x mean diagonal) keeps it finite where a
    direction has no gradient at all; a step beyond ``max_m`` or ``max_rad`` means the linearisation is
    off, so it is clipped and the iteration goes on."""
    H = H.copy()
    H[np.diag_indices_from(H)] += 1e-6 + damping * np.trace(H) / len(H)
    step = np.linalg.solve(H, g)
    if basis is not None:
        step = basis @ step
    sx, sy, st = step
    n = math.hypot(sx, sy)
    if n > max_m:
        sx, sy = sx * max_m / n, sy * max_m / n
    return sx, sy, max(-max_rad, min(max_rad, st)), n


def beam_quadrant(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """Quadrant index (0..3) of world beam directions, as used by ``directional_fields``."""
    q = np.where(dx >= 0, np.where(dy >= 0, 0, 3), np.where(dy >= 0, 1, 2))
    return q.astype(np.int64)


def point_layers(pts: np.ndarray, heading: float, n_layers: int) -> np.ndarray:
    """Layer index of each robot-frame point: its world beam quadrant at ``heading`` for the four
    side-aware layers, 0 for a single layer."""
    if n_layers != 4:
        return np.zeros(len(pts), dtype=np.int64)
    c, s = math.cos(heading), math.sin(heading)
    return beam_quadrant(c * pts[:, 0] - s * pts[:, 1], s * pts[:, 0] + c * pts[:, 1])


def build_pyramid(field0: np.ndarray, n_levels: int = 3) -> list[np.ndarray]:
    """Max-pooled pyramid at full resolution: ``levels[l][..., r, c] = max field0[..., r:r+2^l, c:c+2^l]``.

    The block is anchored at its lower-left cell so that a score at block offset (tx, ty) bounds the
    scores of the offsets (tx..tx+2^l-1, ty..ty+2^l-1) (Olson 2009). Cells past the top/right edge count
    as zero.
    """
    levels = [np.ascontiguousarray(field0, dtype=np.float32)]
    for lv in range(1, n_levels):
        h = 1 << (lv - 1)
        p = levels[-1]
        q = p.copy()
        # Max of the four half-size blocks at (0,0), (0,h), (h,0), (h,h): doubles the block side.
        np.maximum(q[..., :, :-h], p[..., :, h:], out=q[..., :, :-h])
        r = q.copy()
        np.maximum(r[..., :-h, :], q[..., h:, :], out=r[..., :-h, :])
        levels.append(r)
    return levels


# ------------------------------------------------------------------ scans

def scan_points(ranges, angle_increment: float | None = None, range_min: float = 0.12,
                range_max: float = 3.5):
    """Robot-frame end points (N, 2) of the finite beams within [range_min, range_max], and their beam
    indices. NaN (masked) and inf (no return) beams are dropped."""
    r = np.asarray(ranges, dtype=np.float64).ravel()
    if angle_increment is None:
        angle_increment = 2.0 * math.pi / max(1, r.size)
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(r) & (r >= range_min) & (r <= range_max)
    idx = np.flatnonzero(ok)
    a = idx * float(angle_increment)
    rr = r[idx]
    return np.column_stack([rr * np.cos(a), rr * np.sin(a)]), idx


def scan_normals(points: np.ndarray, k: int = 3, max_gap: float = 0.25, line_ratio: float = 0.15):
    """Unit surface normals (N, 2) of ordered scan points by PCA over the 2k+1 neighbours in scan
    order; NaN where fewer than 3 neighbours lie within ``max_gap`` or the patch is not line-like
    (corners, clutter): their eigenvalue ratio exceeds ``line_ratio``."""
    n = len(points)
    out = np.full((n, 2), np.nan)
    if n < 3:
        return out
    offs = np.arange(-k, k + 1)
    nb = points[(np.arange(n)[:, None] + offs[None, :]) % n]  # (N, 2k+1, 2), wraps round the scan
    d = nb - points[:, None, :]
    w = (np.einsum("nki,nki->nk", d, d) <= max_gap * max_gap).astype(np.float64)
    cnt = w.sum(axis=1)
    mean = (nb * w[..., None]).sum(axis=1) / cnt[:, None]
    c = (nb - mean[:, None, :]) * w[..., None]
    sxx = (c[..., 0] ** 2).sum(axis=1)
    syy = (c[..., 1] ** 2).sum(axis=1)
    sxy = (c[..., 0] * c[..., 1]).sum(axis=1)
    # Closed-form 2x2 eigen decomposition: phi is the direction of the line, the normal is its perpendicular.
    phi = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    tr = sxx + syy
    disc = np.sqrt((sxx - syy) ** 2 + 4.0 * sxy * sxy)
    lmin, lmax = 0.5 * (tr - disc), 0.5 * (tr + disc)
    good = (cnt >= 3) & (lmax > 0) & (lmin <= line_ratio * lmax)
    out[good, 0] = -np.sin(phi[good])
    out[good, 1] = np.cos(phi[good])
    return out


# ------------------------------------------------------------------ matching

def _bilinear(f: np.ndarray, u: np.ndarray, v: np.ndarray, layer: np.ndarray):
    """Field value and gradient (per cell) at continuous cell-centre coordinates (u = col, v = row) of
    the (L, H, W) stack ``f``, point i reading layer ``layer[i]``. Outside the array the field is zero."""
    _, h, w = f.shape
    flat = f.ravel()
    u0 = np.floor(u).astype(np.int64)
    v0 = np.floor(v).astype(np.int64)
    inside = (u0 >= 0) & (v0 >= 0) & (u0 < w - 1) & (v0 < h - 1)
    u0c = np.where(inside, u0, 0)
    v0c = np.where(inside, v0, 0)
    a = u - u0c
    b = v - v0c
    i = layer * (h * w) + v0c * w + u0c
    f00 = flat[i]
    f01 = flat[i + 1]
    f10 = flat[i + w]
    f11 = flat[i + w + 1]
    val = (f00 * (1 - a) + f01 * a) * (1 - b) + (f10 * (1 - a) + f11 * a) * b
    du = (f01 - f00) * (1 - b) + (f11 - f10) * b
    dv = (f10 - f00) * (1 - a) + (f11 - f01) * a
    z = ~inside
    val[z] = 0.0
    du[z] = 0.0
    dv[z] = 0.0
    return val, du, dv


def _gauss_newton(f, meta: GridMeta, pts, layer, pose, iters: int, basis: np.ndarray | None = None):
    """Hector-style Gauss-Newton: minimise sum (1 - F(T(pose) p))^2 on the bilinear field F.

    ``basis`` (3 x k) restricts the update to its column span (used for the constrained pose).
    Returns the pose and the field values at it.
    """
    inv = 1.0 / meta.resolution
    x, y, th = (float(v) for v in pose)
    px, py = pts[:, 0], pts[:, 1]
    for _ in range(iters):
        c, s = math.cos(th), math.sin(th)
        rx = c * px - s * py
        ry = s * px + c * py
        # Cell-centre coordinates: the value stored at [r, c] belongs to the centre (c + 0.5, r + 0.5).
        val, du, dv = _bilinear(f, (x + rx - meta.origin_x) * inv - 0.5, (y + ry - meta.origin_y) * inv - 0.5,
                                layer)
        gx, gy = du * inv, dv * inv
        J = np.column_stack([gx, gy, -gx * ry + gy * rx])
        r = 1.0 - val
        if basis is not None:
            J = J @ basis
        sx, sy, st, n = _clipped_step(J.T @ J, J.T @ r, basis, 1e-3, meta.resolution, 0.05)
        x, y, th = x + sx, y + sy, th + st
        if n < 1e-4 and abs(st) < 1e-4:
            break
    c, s = math.cos(th), math.sin(th)
    val, _, _ = _bilinear(f, (x + c * px - s * py - meta.origin_x) * inv - 0.5,
                          (y + s * px + c * py - meta.origin_y) * inv - 0.5, layer)
    return (x, y, th), val


def _wrap(a: float) -> float:
    a = math.fmod(a + math.pi, 2.0 * math.pi)
    if a <= 0.0:
        a += 2.0 * math.pi
    return a - math.pi


def _correlative(levels, meta: GridMeta, pts, layer, prior, search_xy, search_th, p: MatchParams):
    """Coarse-to-fine correlative search; returns (x, y, theta) of the best cell-level candidate."""
    res = meta.resolution
    _, h, w = levels[0].shape
    top = min(p.n_levels, len(levels)) - 1
    # Rotation step: a point at the scan's far range moves about one cell per step (Olson 2009).
    far = float(np.quantile(np.hypot(pts[:, 0], pts[:, 1]), 0.9))
    dth = min(math.radians(2.0), res / max(far, res))
    nth = int(math.ceil(search_th / dth))
    thetas = prior[2] + np.arange(-nth, nth + 1) * dth
    c, s = np.cos(thetas)[:, None], np.sin(thetas)[:, None]
    wx = prior[0] + c * pts[None, :, 0] - s * pts[None, :, 1]
    wy = prior[1] + s * pts[None, :, 0] + c * pts[None, :, 1]
    ix = np.floor((wx - meta.origin_x) / res).astype(np.int64)  # (R, N) cell of each rotated point
    iy = np.floor((wy - meta.origin_y) / res).astype(np.int64)
    wcell = int(math.ceil(search_xy / res))
    # Points that could leave the array at some candidate are dropped once here, so the inner loop is a
    # plain flat gather with no bounds tests.
    ok = ((ix.min(axis=0) - wcell >= 0) & (ix.max(axis=0) + wcell < w)
          & (iy.min(axis=0) - wcell >= 0) & (iy.max(axis=0) + wcell < h))
    if not ok.any():
        return prior, 0.0
    base = layer[ok] * (h * w) + iy[:, ok] * w + ix[:, ok]  # (R, N') flat index per rotation
    flat = [lv.ravel() for lv in levels]
    n_all = float(len(pts))  # points off the array score zero, as if unmapped

    step = 1 << top
    t0 = np.arange(-wcell, wcell + 1, step)
    tx, ty = np.meshgrid(t0, t0, indexing="ij")
    cand_r = np.repeat(np.arange(len(thetas)), tx.size)
    cand_x = np.tile(tx.ravel(), len(thetas))
    cand_y = np.tile(ty.ravel(), len(thetas))

    for level in range(top, -1, -1):
        idx = base[cand_r] + (cand_y * w + cand_x)[:, None]
        sc = flat[level][idx].sum(axis=1) / n_all
        if level == 0:
            break
        if sc.size > p.beam:
            keep = np.argpartition(-sc, p.beam - 1)[: p.beam]
        else:
            keep = np.arange(sc.size)
        half = 1 << (level - 1)
        # Each kept block splits into its four half-size children (lower-left anchored).
        kr, kx, ky = cand_r[keep], cand_x[keep], cand_y[keep]
        cand_r = np.repeat(kr, 4)
        cand_x = (kx[:, None] + np.array([0, half, 0, half])[None, :]).ravel()
        cand_y = (ky[:, None] + np.array([0, 0, half, half])[None, :]).ravel()
        inwin = (np.abs(cand_x) <= wcell) & (np.abs(cand_y) <= wcell)
        cand_r, cand_x, cand_y = cand_r[inwin], cand_x[inwin], cand_y[inwin]
    b = int(np.argmax(sc))
    return (prior[0] + cand_x[b] * res, prior[1] + cand_y[b] * res, float(thetas[cand_r[b]])), float(sc[b])


def _normal_matrix(pts, normals, pose, inlier_mask):
    """Point-to-line Gauss-Newton matrix sum J^T J with J = [n, (R p) x n] over inliers with a normal."""
    ok = inlier_mask & np.isfinite(normals[:, 0])
    c, s = math.cos(pose[2]), math.sin(pose[2])
    px, py = pts[ok, 0], pts[ok, 1]
    nx = c * normals[ok, 0] - s * normals[ok, 1]
    ny = s * normals[ok, 0] + c * normals[ok, 1]
    rx, ry = c * px - s * py, s * px + c * py
    J = np.column_stack([nx, ny, rx * ny - ry * nx])
    return J.T @ J, J, int(ok.sum())


def _subcell_finish(surfels: Surfels, pts, layer, pose, p: MatchParams, basis=None):
    """``refine`` with the MatchParams' sub-cell settings; returns the pose."""
    out, _, _ = refine(surfels, pts, layer, pose, p.refine_iters, basis=basis, huber=p.refine_huber_m,
                       max_dist=p.refine_max_m, lines_only=p.refine_lines_only,
                       point_max_dist=p.refine_point_max_m, anchor=p.refine_anchor)
    return out


def match(field_pyramid, meta: GridMeta, scan_points_robot_frame, prior_pose, search_xy: float = 0.35,
          search_th: float = math.radians(12.0), params: MatchParams | None = None,
          normals: np.ndarray | None = None, surfels: Surfels | None = None,
          anchor: tuple | None = None) -> MatchResult:
    """Match robot-frame scan points against the map's likelihood pyramid, starting from ``prior_pose``.

    Correlative coarse-to-fine search over +-search_xy (m) and +-search_th (rad) on the max-pooled
    levels (Olson 2009), then Gauss-Newton on the bilinear level-0 field (Hector). ``meta`` is the
    GridMeta of the pyramid arrays. ``normals`` are the points' robot-frame normals (``scan_normals``,
    computed here when omitted; they need the points in scan order). The gate is described in the
    module doc; a rejected match still reports its pose, but the caller should keep the prior.
    ``anchor``: see ``jump_support``; the tracker's ``creep_window`` passes the pose dead-reckoned from a
    few scans back, so that a correction made in steps each under ``jump_min_m`` is judged as a whole.
    """
    p = params or MatchParams()
    prior = tuple(float(v) for v in prior_pose)
    pts = np.asarray(scan_points_robot_frame, dtype=np.float64).reshape(-1, 2)
    n = len(pts)
    nan3 = np.full((3, 3), np.inf)
    if n < p.min_points:
        return MatchResult(prior, 0.0, np.zeros((3, 3)), nan3, n, False, "few_points", prior, prior)
    levels = [lv if lv.ndim == 3 else lv[None] for lv in field_pyramid]
    if not float(levels[-1].max(initial=0.0)) > 0.0:
        return MatchResult(prior, 0.0, np.zeros((3, 3)), nan3, n, False, "no_map", prior, prior)
    if normals is None:
        normals = scan_normals(pts)

    # The search only needs a spread-out subset; every point goes into Gauss-Newton.
    # Side-aware fields: each point reads the layer of its world beam direction at the prior heading
    # (a +-12 deg rotation keeps the face it hits in the neighbouring quadrant's layer too).
    layer = point_layers(pts, prior[2], len(levels[0]))
    sel = np.arange(n) if n <= p.coarse_points else np.linspace(0, n - 1, p.coarse_points).astype(np.int64)
    start, _ = _correlative(levels, meta, pts[sel], layer[sel], prior, search_xy, search_th, p)
    field_gn = surfels is None or p.gn_before_refine
    pose, val = _gauss_newton(levels[0], meta, pts, layer, start, p.gn_iters if field_gn else 0)
    if surfels is not None:
        # Sub-cell finish: the bilinear field snaps toward cell centres and grid-aligned headings. Where
        # the scan constrains a direction weakly, the field's gradient can also slide the pose along it,
        # away from the search's cell and into another basin of the finish (docs/slam.md, session 4).
        pose = _subcell_finish(surfels, pts, layer, pose, p)
        _, val = _gauss_newton(levels[0], meta, pts, layer, pose, 0)
    pose = (pose[0], pose[1], _wrap(pose[2]))
    score = float(val.mean())
    inl = val >= p.inlier_field
    H, _, n_in = _normal_matrix(pts, normals, pose, inl)
    with np.errstate(all="ignore"):
        try:
            cov = p.range_sigma ** 2 * np.linalg.inv(H)
        except np.linalg.LinAlgError:
            cov = nan3

    # Degeneracy on a unit-free matrix: the rotation column is scaled by the points' rms range, so all
    # three entries are "metres of point displacement".
    L = max(float(np.sqrt(np.mean(np.sum(pts * pts, axis=1)))), 0.1)
    S = np.diag([1.0, 1.0, 1.0 / L])
    Hs = S @ H @ S
    ev, evec = np.linalg.eigh(Hs)
    lmax = max(float(ev[-1]), 1e-12)
    ratio = float(ev[0]) / lmax
    strong = (ev >= p.degen_ratio * lmax) & (ev >= p.min_constraint)
    res = MatchResult(pose, score, H, cov, n, True, "ok", pose, prior, n_in, ratio)
    if score < p.min_score:
        res.accepted, res.reason, res.constrained_pose = False, "low_score", prior
        return res
    if not strong.all():
        res.accepted, res.reason = False, "degenerate"
        res.free_dirs = S @ evec[:, ~strong]
        # The heading is pinned by any straight wall, so it always stays free: the weak directions are
        # sought among translations, in the Schur complement of the heading (the translation
        # information left once the heading is re-solved), and the subspace is the heading plus the
        # strong translation directions. A weak direction that mixes heading and translation (a near-
        # degenerate room) would otherwise keep the odometry heading, whose error then goes into the map.
        B = None
        if Hs[2, 2] >= p.min_constraint:
            A = Hs[:2, :2] - np.outer(Hs[:2, 2], Hs[2, :2]) / Hs[2, 2]
            ev2, evec2 = np.linalg.eigh(A)
            strong2 = (ev2 >= p.degen_ratio * lmax) & (ev2 >= p.min_constraint)
            cols = [np.array([evec2[0, i], evec2[1, i], 0.0]) for i in np.flatnonzero(strong2)]
            B = np.column_stack(cols + [np.array([0.0, 0.0, 1.0])])
            res.free_dirs = np.array([[evec2[0, i], evec2[1, i], 0.0] for i in np.flatnonzero(~strong2)]).T.reshape(3, -1)
        elif strong.any():
            B = S @ evec[:, strong]
        if B is not None and B.shape[1] == 3:
            res.constrained_pose = pose  # only the heading-translation coupling was weak
        elif B is not None:
            # Keep the correction only along the constrained directions: project the full result onto
            # them, then let Gauss-Newton settle within that subspace.
            Bn = B / np.linalg.norm(B, axis=0)
            d = np.array(pose) - np.array(prior)
            d[2] = _wrap(d[2])
            P = B @ np.linalg.pinv(B)
            start = tuple(np.array(prior) + P @ d)
            if p.degenerate_full_heading:
                # The full solve's heading: re-solving inside the subspace, with the weak translation
                # pinned at the odometry's value, lets the two trade off and can drag the heading towards
                # the odometry's. Measured mixed (docs/slam.md, "Team bench"), so off by default.
                cpose = (start[0], start[1], pose[2])
            else:
                gn = 4 if surfels is None or p.gn_degenerate else 0
                cpose, _ = _gauss_newton(levels[0], meta, pts, layer, start, gn, basis=Bn)
                if surfels is not None:
                    cpose = _subcell_finish(surfels, pts, layer, cpose, p, basis=Bn)
            res.constrained_pose = (cpose[0], cpose[1], _wrap(cpose[2]))
        else:
            res.constrained_pose = prior
    if surfels is not None and res.reason in ("ok", "degenerate"):
        res.proposed = tuple(res.constrained_pose)
        used, res.support = jump_support(surfels, pts, layer, res.constrained_pose, prior, p, anchor=anchor)
        if used != tuple(res.constrained_pose):
            res.jump_refused = True
            res.constrained_pose = used
            if res.accepted:
                res.pose = used
    return res
