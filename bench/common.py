"""What the benches and the tests share: where the shared data folder is, and builders of synthetic test
scenes (a room's lidar scan, a grid with doored walls, a world map cut into robot-frame crops).

Not product code. The benches import it as ``bench.common`` (each puts the repository root on
``sys.path``); the tests too (tests/conftest.py puts the root there), and tests/conftest.py builds its
``shared_maps`` fixture on ``shared_dir``.

The shared folder is ``../shared`` beside the checkout (its maps in ``maps/``), or wherever the
environment variable ``RELAYMAP_SHARED`` points.
"""
from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from mapcore.grid import FREE, OCCUPIED, UNKNOWN, GridMeta

ROOT = Path(__file__).resolve().parents[1]
SHARED_ENV = "RELAYMAP_SHARED"


# ------------------------------------------------------------------------------ the shared folder
def shared_dir() -> Path:
    """The shared data folder: $RELAYMAP_SHARED if set, else ``shared`` beside the repository."""
    env = os.environ.get(SHARED_ENV)
    return Path(env) if env else ROOT.parent / "shared"


def shared_maps_missing(maps: Path) -> str:
    """The message for a missing shared maps folder: the path looked for and how to point elsewhere."""
    env = os.environ.get(SHARED_ENV)
    why = f"{SHARED_ENV}={env}" if env else f"{SHARED_ENV} unset, so ../shared beside the checkout"
    return (f"shared maps folder not found: {maps} ({why}); set {SHARED_ENV} to the shared data folder,"
            f" the one that holds maps/")


def shared_maps() -> Path:
    """For bench scripts: the shared maps folder, or exit with ``shared_maps_missing``'s message."""
    maps = shared_dir() / "maps"
    if not maps.is_dir():
        raise SystemExit(shared_maps_missing(maps))
    return maps


def load_shared_map(name: str):
    """For bench scripts: ``(grid, meta)`` of the shared map ``name`` (maps/<name>.yaml)."""
    from mapcore.mapio import load_map

    path = shared_maps() / f"{name}.yaml"
    if not path.is_file():
        raise SystemExit(f"shared map {path} not found")
    return load_map(path)


# ----------------------------------------------------------------------------------- synthetic scenes
def room_scan(pose, half, n=360, range_max=3.5, noise=0.0, rng=None):
    """Ranges from pose to the walls of the square room [-half, half]^2 (beam 0 ahead, CCW), with
    Gaussian noise of ``noise`` metres drawn from ``rng``; beyond range_max: inf."""
    x, y, th = pose
    a = th + np.arange(n) * (2 * math.pi / n)
    c, s = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (half - x) / c, np.where(c < 0, (-half - x) / c, np.inf))
        ty = np.where(s > 0, (half - y) / s, np.where(s < 0, (-half - y) / s, np.inf))
    d = np.minimum(tx, ty)
    if noise:
        d = d + rng.normal(0, noise, n)
    return np.where(d <= range_max, d, np.inf)


def doored_walls_grid(shape=(300, 400), obstacles=0.02, seed=0):
    """A free grid with random single-cell obstacles (fraction ``obstacles``) and a wall every 50 rows,
    each with a door at columns 10 to 29."""
    rng = np.random.default_rng(seed)
    g = np.full(shape, FREE, np.int8)
    g[rng.random(g.shape) < obstacles] = OCCUPIED
    g[::50, :] = OCCUPIED
    g[::50, 10:30] = FREE
    return g


# ------------------------------------------------------------------ a world map cut into robot maps
def invert(a):
    """The inverse of the 2D transform a = (x, y, theta)."""
    from mapcore.poses import relative

    return relative(a, (0.0, 0.0, 0.0))


def transform_error(T, truth):
    """(metres, degrees) between two transforms."""
    d = math.atan2(math.sin(T[2] - truth[2]), math.cos(T[2] - truth[2]))
    return math.hypot(T[0] - truth[0], T[1] - truth[1]), abs(math.degrees(d))


def known_box(grid, meta):
    """(x0, y0, x1, y1) in metres of the grid's known (not unknown) cells."""
    rr, cc = np.nonzero(grid != UNKNOWN)
    r = meta.resolution
    return (meta.origin_x + cc.min() * r, meta.origin_y + rr.min() * r,
            meta.origin_x + (cc.max() + 1) * r, meta.origin_y + (rr.max() + 1) * r)


def frac_box(grid, meta, fx0, fy0, fx1, fy1):
    """A box given as fractions of the world map's known extent."""
    x0, y0, x1, y1 = known_box(grid, meta)
    return (x0 + fx0 * (x1 - x0), y0 + fy0 * (y1 - y0), x0 + fx1 * (x1 - x0), y0 + fy1 * (y1 - y0))


def robot_map(wgrid, wmeta, box, pose, res=None, origin=(0.0, 0.0)):
    """The map a robot that started at world ``pose`` holds of the world box (x0, y0, x1, y1): a grid in
    its own frame at ``res``, its lower-left corner moved by ``origin`` metres off the lattice.

    Each cell takes the world cell under its centre (nearest neighbour). A coarser cell looks at a few
    points across it and is occupied if any is, else free if any is, as a robot mapping at that
    resolution would mark a thin wall."""
    res = wmeta.resolution if res is None else res
    x0, y0, x1, y1 = box
    tx, ty, th = pose
    c, s = math.cos(th), math.sin(th)
    xs, ys = np.array([x0, x1, x0, x1]) - tx, np.array([y0, y0, y1, y1]) - ty
    xr, yr = c * xs + s * ys, -s * xs + c * ys                     # box corners in the robot frame
    ox = math.floor(xr.min() / res) * res - 2 * res + origin[0]
    oy = math.floor(yr.min() / res) * res - 2 * res + origin[1]
    w = int(math.ceil((xr.max() - ox) / res)) + 2
    h = int(math.ceil((yr.max() - oy) / res)) + 2
    k = max(1, int(math.ceil(res / wmeta.resolution)))           # sample points per cell side
    occ = np.zeros((h, w), bool)
    free = np.zeros((h, w), bool)
    cc, rr = np.meshgrid(np.arange(w), np.arange(h))
    for fy in (np.arange(k) + 0.5) / k:
        for fx in (np.arange(k) + 0.5) / k:
            px, py = ox + (cc + fx) * res, oy + (rr + fy) * res
            wx, wy = c * px - s * py + tx, s * px + c * py + ty     # sample points in the world
            wc = np.floor((wx - wmeta.origin_x) / wmeta.resolution).astype(int)
            wr = np.floor((wy - wmeta.origin_y) / wmeta.resolution).astype(int)
            inside = ((wx >= x0) & (wx < x1) & (wy >= y0) & (wy < y1)
                      & (wr >= 0) & (wr < wgrid.shape[0]) & (wc >= 0) & (wc < wgrid.shape[1]))
            v = np.full((h, w), UNKNOWN, np.int8)
            v[inside] = wgrid[wr[inside], wc[inside]]
            occ |= v == OCCUPIED
            free |= v == FREE
    g = np.full((h, w), UNKNOWN, np.int8)
    g[free] = FREE
    g[occ] = OCCUPIED
    return g, GridMeta(res, ox, oy)


# Four overlapping quadrants as fractions of a map's known extent (30 % overlap), one per robot 1..4.
QUADRANTS = {1: (0, 0, 0.65, 0.65), 2: (0.35, 0, 1, 0.65), 3: (0, 0.35, 0.65, 1), 4: (0.35, 0.35, 1, 1)}


def quadrant_maps(wgrid, wmeta, poses, res=None, origins=None):
    """{robot id: (grid, meta)}: robot k (1..4) holds quadrant k of the world map in its own frame,
    started at ``poses[k]``, at ``res[k]`` (None: the world's) with its origin moved by ``origins[k]``."""
    res = res or {}
    origins = origins or {}
    return {rid: robot_map(wgrid, wmeta, frac_box(wgrid, wmeta, *QUADRANTS[rid]), poses[rid],
                           res.get(rid), origins.get(rid, (0.0, 0.0)))
            for rid in sorted(poses)}
