"""Ground-truth metrics: reachable space, what a lidar can see (m_complete), completion, rendering.

Used only by the world process; agents and central never see the true map.
"""
from __future__ import annotations

import gzip
import hashlib
import json
import math
import os
from pathlib import Path

import numpy as np
from scipy import ndimage

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta, cell_to_world, world_to_cell
from mapcore.traversability import reachable_free
from world.visibility import visible_cells  # noqa: F401  (m_complete's ray casting, re-exported)

def _cache_dir(cache_dir) -> Path:
    if cache_dir is not None:
        return Path(cache_dir)
    return Path(os.environ.get("RELAYMAP_CACHE", Path.home() / ".cache" / "relaymap"))


def complete_mask_cached(scenario_key: str, grid: np.ndarray, meta: GridMeta, source_xy, robot_radius: float,
                         range_max: float = 3.5, stride_m: float = 0.25, n_beams: int = 360,
                         cache_dir=None, progress=None) -> np.ndarray:
    """``visible_cells`` of ``reachable_free``, cached on disk by a hash of the grid and every parameter.

    The cache lives in ``cache_dir``, else $RELAYMAP_CACHE, else ~/.cache/relaymap. ``progress(done,
    total)`` hears how the casting goes when the mask has to be computed (seconds on a campus-size map).
    """
    g = np.ascontiguousarray(grid, dtype=np.int8)
    hsh = hashlib.sha256()
    hsh.update(g.tobytes())
    hsh.update(repr((g.shape, meta.resolution, meta.origin_x, meta.origin_y, float(source_xy[0]),
                     float(source_xy[1]), float(robot_radius), float(range_max), float(stride_m),
                     int(n_beams), "v1")).encode())
    safe = "".join(ch if ch.isalnum() or ch in "-_" else "_" for ch in str(scenario_key)) or "map"
    path = _cache_dir(cache_dir) / f"complete_{safe}_{hsh.hexdigest()[:20]}.npy"
    if path.is_file():
        try:
            mask = np.load(path, allow_pickle=False)
            if mask.shape == g.shape and mask.dtype == bool:
                return mask
        except (OSError, ValueError):
            pass  # a corrupt cache entry is recomputed and overwritten
    reach = reachable_free(g, meta, source_xy, robot_radius)
    mask = visible_cells(g, meta, reach, range_max=range_max, stride_m=stride_m, n_beams=n_beams, progress=progress)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
        with open(tmp, "wb") as f:
            np.save(f, mask, allow_pickle=False)
        os.replace(tmp, path)
    except OSError:
        pass  # caching is an optimisation; a read-only home must not break evaluation
    return mask


# A point this close to a cell boundary (in cells) lies on it. Where one grid's cell centres sit on
# the other's boundaries (the house's true map is half a cell off the merged map's lattice), floor()
# alone picks a side by rounding noise, column by column: one house run's occupied precision read
# 0.950, and 0.913 or 0.9996 with the true map moved a micrometre one way or the other.
_ON_BOUNDARY = 1e-6


def _touching(coords, origin: float, resolution: float) -> list:
    """Along one axis: the distinct arrays of cell indices whose closed interval holds each coordinate
    (one array when every coordinate is well inside a cell, two when some lie on a boundary)."""
    u = (np.asarray(coords, dtype=float) - origin) / resolution
    lo = np.floor(u - _ON_BOUNDARY).astype(np.int64)
    hi = np.floor(u + _ON_BOUNDARY).astype(np.int64)
    return [lo] if np.array_equal(lo, hi) else [lo, hi]


def cells_touching(meta: GridMeta, x, y) -> list:
    """The grid cells whose closed square holds each point (x, y): one for a point inside a cell, two on
    an edge, four on a corner, as (rows, cols) index arrays, one pair for each side a point may take
    (a single pair when every point is well inside a cell)."""
    cols = _touching(x, meta.origin_x, meta.resolution)
    rows = _touching(y, meta.origin_y, meta.resolution)
    return [(r, c) for r in rows for c in cols]


def known_on_true_grid(merged_grid: np.ndarray, merged_meta: GridMeta, true_shape, true_meta: GridMeta) -> np.ndarray:
    """For each true-grid cell, the share of the merged cells its centre touches that are known: 0 or 1,
    or a half (a quarter) for a centre on a merged cell's edge (corner) with known and unknown sides
    (``cells_touching``)."""
    h, w = true_shape
    xs = true_meta.origin_x + (np.arange(w) + 0.5) * true_meta.resolution
    ys = true_meta.origin_y + (np.arange(h) + 0.5) * true_meta.resolution
    mg = np.asarray(merged_grid)
    mh, mw = mg.shape
    # the lattice is separable: columns come from x alone, rows from y alone
    row_sides = _touching(ys, merged_meta.origin_y, merged_meta.resolution)
    col_sides = _touching(xs, merged_meta.origin_x, merged_meta.resolution)
    known = np.zeros((h, w), dtype=np.float64)
    for rows in row_sides:
        for cols in col_sides:
            rin = (rows >= 0) & (rows < mh)
            cin = (cols >= 0) & (cols < mw)
            sub = mg[np.clip(rows, 0, mh - 1)][:, np.clip(cols, 0, mw - 1)]
            known += (sub != UNKNOWN) & rin[:, None] & cin[None, :]
    return known / (len(row_sides) * len(col_sides))


def completion_pct(merged_grid: np.ndarray, merged_meta: GridMeta, complete_mask: np.ndarray,
                   true_meta: GridMeta) -> float:
    """P = m_partial / m_complete * 100, counted on the true grid (only inside ``complete_mask``)."""
    total = int(np.count_nonzero(complete_mask))
    if total == 0:
        return 0.0
    known = known_on_true_grid(merged_grid, merged_meta, complete_mask.shape, true_meta)
    return 100.0 * float(known[complete_mask].sum()) / total


def map_quality(merged_grid: np.ndarray, merged_meta: GridMeta, true_grid: np.ndarray, true_meta: GridMeta) -> dict:
    """Precision of the merged map against the truth, cell by cell on the merged grid.

    occupied_precision: share of cells the merged map calls occupied that lie within one cell of a true
    wall (anything solid, or outside the true map). free_precision: share of cells it calls free that
    are truly free. A merged cell is judged against each true cell its centre touches
    (``cells_touching``) and scores the share of them that make it right: a centre on a true cell's
    edge is half on each side, so the figure does not hang on which way the two lattices' rounding falls.
    """
    mg = np.asarray(merged_grid)
    rows, cols = np.nonzero(mg != UNKNOWN)
    if rows.size == 0:
        return {"occupied_precision": None, "free_precision": None}
    x, y = cell_to_world(merged_meta, rows, cols)
    h, w = true_grid.shape
    solid = np.asarray(true_grid) != FREE
    near_wall = ndimage.binary_dilation(solid, structure=np.ones((3, 3), bool))
    sides = cells_touching(true_meta, x, y)
    is_wall = np.zeros(rows.size, dtype=np.float64)
    is_free = np.zeros(rows.size, dtype=np.float64)
    for tr, tc in sides:
        inside = (tr >= 0) & (tr < h) & (tc >= 0) & (tc < w)
        trc, tcc = np.clip(tr, 0, h - 1), np.clip(tc, 0, w - 1)
        is_wall += ~inside | near_wall[trc, tcc]
        is_free += inside & ~solid[trc, tcc]
    is_wall /= len(sides)
    is_free /= len(sides)
    occ = mg[rows, cols] == OCCUPIED
    free = mg[rows, cols] == FREE
    out = {}
    out["occupied_precision"] = round(float(np.mean(is_wall[occ])), 4) if occ.any() else None
    out["free_precision"] = round(float(np.mean(is_free[free])), 4) if free.any() else None
    return out


def ate(estimates, truths) -> dict:
    """Absolute trajectory error of matched poses (both in the robot's own frame, which starts at the
    same origin, so no alignment is applied): RMSE and max of position (m) and heading (deg)."""
    e = np.asarray(estimates, dtype=float).reshape(-1, 3)
    g = np.asarray(truths, dtype=float).reshape(-1, 3)
    if e.shape[0] == 0:
        return {"rmse_m": None, "max_m": None, "rmse_deg": None, "max_deg": None, "n": 0}
    d = np.hypot(e[:, 0] - g[:, 0], e[:, 1] - g[:, 1])
    a = np.degrees(np.abs((e[:, 2] - g[:, 2] + np.pi) % (2 * np.pi) - np.pi))
    return {"rmse_m": round(float(np.sqrt(np.mean(d ** 2))), 4), "max_m": round(float(d.max()), 4),
            "rmse_deg": round(float(np.sqrt(np.mean(a ** 2))), 3), "max_deg": round(float(a.max()), 3),
            "n": int(e.shape[0])}


TRAJECTORY_COLUMNS = ("robot", "t", "true_x", "true_y", "true_th", "est_x", "est_y", "est_th",
                      "odom_x", "odom_y", "odom_th")


def write_trajectories(path, dt: float, rows: dict) -> Path:
    """Write every robot's matched poses as gzipped CSV (``TRAJECTORY_COLUMNS``), one row per lidar tick
    at which the robot reported an estimate: the true pose, the estimate and raw odometry, all in the
    robot's own frame (its start pose is the origin), ``t`` in sim seconds. ``rows``: robot -> (ticks,
    truth, estimate, odometry), as ``world.trajectory_log.TrajectoryLog.matched`` gives them. These are
    the rows ``ate`` summarises, so a user can recompute ATE, RPE or drift over time with the tool of
    their choice. Written atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    with gzip.open(tmp, "wt", encoding="utf-8", newline="") as f:
        f.write(",".join(TRAJECTORY_COLUMNS) + "\n")
        for r in sorted(rows):
            ticks, truth, est, odom = rows[r]
            for k, g, e, o in zip(np.asarray(ticks).tolist(), np.asarray(truth).tolist(), np.asarray(est).tolist(),
                                  np.asarray(odom).tolist()):
                f.write(f"{r},{k * dt:.2f},{g[0]:.4f},{g[1]:.4f},{g[2]:.5f},{e[0]:.4f},{e[1]:.4f},{e[2]:.5f},"
                        f"{o[0]:.4f},{o[1]:.4f},{o[2]:.5f}\n")
    os.replace(tmp, path)
    return path


def path_length(poses) -> float:
    """Total length of a polyline of (x, y) or (x, y, theta) poses."""
    if len(poses) < 2:
        return 0.0
    xy = np.asarray([(p[0], p[1]) for p in poses], dtype=float)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum())


# BGR, distinguishable on white and grey.
PALETTE = [(180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148),
           (75, 86, 140), (194, 119, 227), (34, 189, 188), (207, 190, 23), (127, 127, 127)]


def render_final(path_png, merged_grid, merged_meta: GridMeta, true_grid, true_meta: GridMeta,
                 paths: dict, source_xy, final_poses: dict, links: list, robot_radius: float = 0.2,
                 title: str | None = None) -> Path:
    """Draw the merged map over faint true walls, robot paths, robots, the source and radio links."""
    import cv2

    tg = np.asarray(true_grid)
    h, w = tg.shape
    scale = max(1, int(math.ceil(800 / w)))
    known = known_on_true_grid(merged_grid, merged_meta, tg.shape, true_meta) > 0
    # Merged values sampled at true cell centres, so both layers share one raster.
    xs = true_meta.origin_x + (np.arange(w) + 0.5) * true_meta.resolution
    ys = true_meta.origin_y + (np.arange(h) + 0.5) * true_meta.resolution
    mg = np.asarray(merged_grid)
    _, cols = world_to_cell(merged_meta, xs, np.zeros_like(xs))
    rows, _ = world_to_cell(merged_meta, np.zeros_like(ys), ys)
    sub = mg[np.clip(rows, 0, mg.shape[0] - 1)][:, np.clip(cols, 0, mg.shape[1] - 1)]
    img = np.full((h, w, 3), 205, dtype=np.uint8)
    img[tg == 100] = (170, 170, 170)
    img[known & (sub == FREE)] = (255, 255, 255)
    img[known & (sub >= 50)] = (0, 0, 0)
    img = np.ascontiguousarray(img[::-1])  # north up: image row 0 is the largest y
    img = cv2.resize(img, (w * scale, h * scale), interpolation=cv2.INTER_NEAREST)
    H = h * scale
    px_per_m = scale / true_meta.resolution

    def px(x, y):
        return (int(round((x - true_meta.origin_x) * px_per_m)), int(round(H - (y - true_meta.origin_y) * px_per_m)))

    for a, b in links:
        cv2.line(img, px(*a[:2]), px(*b[:2]), (60, 200, 60), 1, cv2.LINE_AA)
    for rid in sorted(paths):
        pts = paths[rid]
        if len(pts) >= 2:
            arr = np.array([px(p[0], p[1]) for p in pts], dtype=np.int32).reshape(-1, 1, 2)
            cv2.polylines(img, [arr], False, PALETTE[int(rid) % len(PALETTE)], 2, cv2.LINE_AA)
    rad = max(4, int(round(robot_radius * px_per_m)))
    for rid in sorted(final_poses):
        x, y, th = final_poses[rid]
        col = PALETTE[int(rid) % len(PALETTE)]
        c = px(x, y)
        cv2.circle(img, c, rad, col, -1, cv2.LINE_AA)
        cv2.circle(img, c, rad, (0, 0, 0), 1, cv2.LINE_AA)
        tip = (int(round(c[0] + rad * math.cos(th))), int(round(c[1] - rad * math.sin(th))))
        cv2.line(img, c, tip, (255, 255, 255), 2, cv2.LINE_AA)
    for rid in sorted(final_poses):  # labels last, so no robot disc covers another's label
        c = px(*final_poses[rid][:2])
        cv2.putText(img, str(rid), (c[0] + rad + 2, c[1] - rad), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1,
                    cv2.LINE_AA)
    cv2.drawMarker(img, px(*source_xy[:2]), (0, 0, 230), cv2.MARKER_STAR, max(14, 2 * rad), 2, cv2.LINE_AA)
    if title:
        cv2.putText(img, title, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 2, cv2.LINE_AA)
    path_png = Path(path_png)
    path_png.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(path_png), img):
        raise OSError(f"cannot write {path_png}")
    return path_png


def _jsonable(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (set, frozenset)):
        return sorted(o)
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def _finite(o):
    # JSON has no NaN or infinity; an undefined metric is written as null.
    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    return o


def write_result(path, result: dict) -> Path:
    """Write ``result`` as JSON (indent 2), keys in insertion order, atomically; NaN becomes null."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(_finite(result), indent=2, default=_jsonable, allow_nan=False)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp")
    tmp.write_text(text + "\n", encoding="utf-8")
    os.replace(tmp, path)
    return path
