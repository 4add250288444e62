"""Robots seen but not heard: robot-sized discs in the scan that the map does not explain (docs/slam.md,
"Teammates seen but not heard").

A robot masks the beams that end on a teammate whose beacon it hears (``Robot._mask_teammates``). A
teammate in lidar view but out of radio reach has no beacon, so without this filter its hits go into the
map as a wall: house, 4 robots at 3 m, seed 1, robot 4 drew robot 3 (a relay it saw through a doorway
3.0 to 3.4 m away but could not hear) across the 1 m hallway, the last frontier was dropped as
unreachable and the run ended at 51.2 %.

``find_phantoms`` finds such teammates in the scan by shape, and asks the robot's own map whether it
already explains them:

1. **Segments.** Consecutive hit beams whose ranges differ by at most ``break_m`` form a segment.
2. **Standing free.** A teammate stands in front of what lies behind it: the beams on both sides of the
   segment end at least ``break_m`` farther, or hit nothing while the segment's edge is ``break_m``
   short of the lidar's range (a wall can end just beyond it). Or, half hidden, as robot 3 behind the
   door jamb in most sightings of the known case: one side ``partial_step_m`` farther and on the other
   an object at least ``partial_step_m`` nearer. A wall, a corner or a door post continues on a side;
   a wall seen at a grazing angle steps only 0.1 to 0.2 m between beams, less than ``partial_step_m``.
3. **Robot-sized and round.** At least ``min_hits`` hits, a chord from ``min_chord_frac`` radii
   (``min_partial_chord_frac`` half hidden) to a diameter + ``chord_slack_m``, a disc of the robot's
   radius fitting the points (``agents.matefix.fit_disc``) to at most ``max_fit_rms_m`` rms with its
   centre behind them, and a straight line fitting at least ``min_line_ratio`` times worse (a flat face
   of a robot's width, or a wall piece seen through a gap, fits a 0.2 m disc about as well as a line).
4. **Not in the map.** At most ``max_explained`` of its end points have a cell of log-odds
   >= ``explained_logodds`` within one cell. A round object mapped before from any other view is kept.

The robot drops the beams of every disc found (NaN) before the scan matcher and the map, as it drops the
heard teammates' beams, and ``erase_seen_side`` takes back what an earlier scan that missed the teammate
drew of it. Everything here is a pure function of the scan, the robot's estimate and its own log-odds
grid: no beacon, no truth.

Measured (docs/slam.md): on 3000 scans at random poses in each of the house and the office with no robot
in view, beams were dropped in 1 and 7 scans (5 beams each, wall pieces seen through gaps); of discs
placed 0.5 to 3.2 m away in free space, 98 % and 97 % were found in single scans. Closed loop, house 4
robots 3 m seed 1 went from 51.2 % to 94.45 % (occupied / free precision 0.9996 / 0.9994), and house 3
robots 4 m seed 1, where every teammate in view is heard, is the same run to the last digit. Office 3
robots 4 m seed 1: it fired once, correctly (a heard teammate the beacon mask missed), the run then took
other paths and its map fell from 0.9439 / 0.9960 to 0.8715 / 0.9885; over seeds it has not been judged.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from agents.matefix import fit_disc

__all__ = ["PhantomParams", "drop_phantoms", "erase_seen_side", "find_phantoms", "phantom_beams"]


@dataclass(frozen=True)
class PhantomParams:
    break_m: float = 0.1          # a range step this large between neighbouring beams ends a segment
    min_hits: int = 4             # hits a segment needs to be judged
    min_chord_frac: float = 1.2   # its chord at least this many radii (a 0.15 m wall end is narrower)
    chord_slack_m: float = 0.06   # and at most a diameter plus this (beam spacing and noise)
    max_fit_rms_m: float = 0.012  # the disc fit's rms (lidar noise 1 cm)
    min_line_ratio: float = 1.5   # and a straight line's rms at least this many times it
    max_explained: float = 0.5    # share of its end points the map may already hold as occupied
    # log-odds from which a cell counts as mapped structure: about three hits more than passes (+0.85 a
    # hit, -0.4 a pass), so that the odd scan whose teammate the shape test missed does not make the map
    # "explain" that teammate from then on
    explained_logodds: float = 2.0
    # a disc half hidden by something nearer (a door jamb) on one side, free on the other: judged too,
    # with a chord of at least this many radii
    partial: bool = True
    min_partial_chord_frac: float = 0.75
    # and both of its sides steps of at least this much (a wall seen at a grazing angle steps 0.1-0.2 m
    # from beam to beam, and would otherwise look like a disc cut by an object in front)
    partial_step_m: float = 0.3
    # a no-hit beam counts as reaching this far beyond range_max (0: an edge must be break_m short of it)
    beyond_m: float = 0.0
    range_min: float = 0.12
    range_max: float = 3.5


def _segments(r: np.ndarray, hit: np.ndarray, break_m: float):
    """Runs of consecutive hit beams (indices, wrapping round the scan) with range steps <= break_m."""
    n = len(r)
    if hit.all():
        joined = np.abs(np.diff(np.append(r, r[0]))) <= break_m
        if joined.all():
            return []  # one closed ring: nothing stands free
    else:
        joined = hit & np.roll(hit, -1) & (np.abs(np.roll(r, -1) - r) <= break_m)
    # start the walk after a break, so that no segment is cut at index 0
    start = int(np.flatnonzero(~joined)[0]) + 1
    out, cur = [], []
    for k in range(n):
        i = (start + k) % n
        if hit[i]:
            cur.append(i)
        if not joined[i]:
            if cur:
                out.append(cur)
            cur = []
    if cur:
        out.append(cur)
    return out


def find_phantoms(ranges, pose, radius: float, logodds=None, meta=None, p: PhantomParams | None = None):
    """The robot-sized discs in ``ranges`` (one full turn, beam 0 ahead, counter-clockwise) that the map does
    not explain (module doc): a list of (beam indices, disc centre in the body frame). ``pose``: the robot's
    estimate in the frame of ``logodds`` (the robot's log-odds array, origin ``meta``); without a map only
    the shape is judged. NaN beams (teammates already masked) count as no hits."""
    p = p or PhantomParams()
    r = np.asarray(ranges, dtype=np.float64).ravel()
    n = len(r)
    out = []
    if n < 3:
        return out
    with np.errstate(invalid="ignore"):
        hit = np.isfinite(r) & (r > p.range_min) & (r <= p.range_max)
    if not hit.any():
        return out
    inc = 2.0 * math.pi / n
    ang = np.arange(n) * inc
    rr = np.where(hit, r, 0.0)
    # how far each beam goes, for the neighbour test: a no-hit beam at least to range_max (a wall just
    # beyond it may be there), a dropped one (NaN: a teammate masked, or too short) not at all
    behind = np.where(hit, r, np.where(np.isnan(r) | (r <= p.range_min), 0.0, p.range_max + p.beyond_m))
    bx, by = rr * np.cos(ang), rr * np.sin(ang)
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    lo_chord, hi_chord = p.min_chord_frac * radius, 2.0 * radius + p.chord_slack_m
    for seg in _segments(rr, hit, p.break_m):
        if len(seg) < p.min_hits or len(seg) > n // 2:
            continue
        free = occluded = wide = 0
        for edge, k in ((seg[0], (seg[0] - 1) % n), (seg[-1], (seg[-1] + 1) % n)):
            if behind[k] >= rr[edge] + p.break_m:
                free += 1  # the beam beside it goes on past: it ends here
                wide += behind[k] >= rr[edge] + p.partial_step_m
            elif hit[k] and rr[k] <= rr[edge] - p.partial_step_m:
                occluded += 1  # something well in front hides the rest of it
        if free < 2 and not (p.partial and wide == 1 and occluded == 1):
            continue  # it continues on a side, or it is at the range's end: not standing free
        pts = np.column_stack([bx[seg], by[seg]])
        chord = float(np.hypot(*(pts[-1] - pts[0])))
        if not (lo_chord if free == 2 else p.min_partial_chord_frac * radius) <= chord <= hi_chord:
            continue
        fit = fit_disc(pts, radius)
        if fit is None or fit[1] > p.max_fit_rms_m:
            continue
        if np.hypot(*fit[0]) <= float(np.hypot(*pts.mean(axis=0))):
            continue  # the centre must be behind the arc: a concave corner is not a robot
        if _line_rms(pts) < p.min_line_ratio * fit[1]:
            continue  # a straight face fits about as well: round is not shown
        if logodds is not None and _explained(pts, (x, y, c, s), logodds, meta, p.explained_logodds) > p.max_explained:
            continue
        out.append((np.asarray(seg), fit[0]))
    return out


def phantom_beams(ranges, pose, radius: float, logodds=None, meta=None, p: PhantomParams | None = None) -> np.ndarray:
    """Boolean mask of the beams of ``ranges`` that end on a disc of ``find_phantoms``."""
    out = np.zeros(np.asarray(ranges).size, bool)
    for seg, _ in find_phantoms(ranges, pose, radius, logodds, meta, p):
        out[seg] = True
    return out


def erase_seen_side(logodds, meta, pose, centre_body, radius: float, margin_m: float = 0.03) -> int:
    """Take back what earlier scans drew of a disc seen now: cells of ``logodds`` (in place) within
    ``radius + margin_m`` of its centre, on the half that faces the robot at ``pose``, that hold hits
    (log-odds > 0) go back to unknown (0). A scan the shape test missed (a teammate half hidden, or
    at the lidar's range) draws a few cells there; the teammate now stands on them, so no wall can, and
    the half facing the robot is the half the scan just saw free around it. Returns the cells reset."""
    x, y, th = (float(v) for v in pose)
    c, s = math.cos(th), math.sin(th)
    cx = x + c * float(centre_body[0]) - s * float(centre_body[1])
    cy = y + s * float(centre_body[0]) + c * float(centre_body[1])
    res = meta.resolution
    reach = radius + margin_m
    k = int(math.ceil(reach / res)) + 1
    col0 = int(math.floor((cx - meta.origin_x) / res))
    row0 = int(math.floor((cy - meta.origin_y) / res))
    h, w = logodds.shape
    r0, r1 = max(row0 - k, 0), min(row0 + k + 1, h)
    c0, c1 = max(col0 - k, 0), min(col0 + k + 1, w)
    if r0 >= r1 or c0 >= c1:
        return 0
    rr, cc = np.mgrid[r0:r1, c0:c1]
    px = meta.origin_x + (cc + 0.5) * res - cx
    py = meta.origin_y + (rr + 0.5) * res - cy
    win = logodds[r0:r1, c0:c1]
    sel = (np.hypot(px, py) <= reach) & (px * (x - cx) + py * (y - cy) > 0.0) & (win > 0.0)
    win[sel] = 0.0
    return int(sel.sum())


def _line_rms(pts) -> float:
    """Rms distance of ``pts`` from their best straight line."""
    q = pts - pts.mean(axis=0)
    return float(np.linalg.svd(q, compute_uv=False)[-1] / math.sqrt(len(pts)))


def _explained(pts, pose, logodds, meta, level: float) -> float:
    """Share of the body-frame points ``pts`` with an occupied cell of the map within one cell."""
    x, y, c, s = pose
    wx = x + c * pts[:, 0] - s * pts[:, 1]
    wy = y + s * pts[:, 0] + c * pts[:, 1]
    res = meta.resolution
    col = np.floor((wx - meta.origin_x) / res).astype(np.int64)
    row = np.floor((wy - meta.origin_y) / res).astype(np.int64)
    h, w = logodds.shape
    occ = np.zeros(len(pts), bool)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            rr, cc = row + dr, col + dc
            ok = (rr >= 0) & (rr < h) & (cc >= 0) & (cc < w)
            occ[ok] |= logodds[rr[ok], cc[ok]] >= level
    return float(occ.mean())


def drop_phantoms(ranges, pose, radius: float, logodds=None, meta=None, p: PhantomParams | None = None):
    """``ranges`` with the beams of ``find_phantoms`` set to NaN (a copy when any is dropped), and the
    discs found ((beam indices, centre in the body frame) each)."""
    found = find_phantoms(ranges, pose, radius, logodds, meta, p)
    if not found:
        return ranges, found
    out = np.array(ranges, dtype=np.float64, copy=True)
    for seg, _ in found:
        out[seg] = np.nan
    return out, found
