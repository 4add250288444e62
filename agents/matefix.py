"""Teammates as landmarks (docs/slam.md, "Method", step 7; on by default).

In a corridor the scan matcher cannot see where along it the robot is, and that position is the
odometry's random walk (docs/slam.md, "Where the error is"). A teammate in view is a landmark whose position
the team already knows: its beacon carries its estimate in the common frame. This robot sees the
teammate's disc in its own scan, so the disc's centre relative to the robot, turned by the robot's
heading, says where the robot is, along the corridor too. ``fit_disc`` measures the centre from the
scan's hits on the disc. ``fix_tracked`` fuses it in a small Kalman filter over this robot's error and
the teammate's beacon error, so that a teammate whose own estimate is off is learnt rather than
followed, and corrects the robot along the matcher's weak direction only. A moving teammate's beacon
is carried forward to the scan (``carried_forward``). Fusing every sighting as new evidence instead was
measured and not taken: it walks the robot onto a displaced teammate (docs/slam.md, "Measured and not
taken").

Everything here is a pure function of what the robot has: its scan, its estimate, the weak direction of
its last match, and the teammate's beacon. Nothing reads the truth.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

__all__ = ["MateFixParams", "MateTrack", "carried_forward", "carried_var", "fit_disc", "fix_tracked"]


@dataclass(frozen=True)
class MateFixParams:
    min_hits: int = 6              # hits on the disc needed to fit its centre
    max_fit_rms_m: float = 0.015   # a fit worse than this is something else (a wall behind, two robots)
    still_speed: float = 0.02      # m/s: the teammate's beaconed speed below which it is a landmark
    odom_sigma_m: float = 0.015    # the odometry's along-track random walk, per sqrt(m) unconstrained
    # Floor of the teammate's own position error. 0.05 m, not the 0.02 m a well-localised robot has: a
    # teammate that re-localised onto its own displaced map claims no drift (docs/slam.md, "Measured and not taken":
    # 0.02 m pulled good robots onto bad teammates, 0.05 m kept the corridor fixes and not that).
    mate_sigma_m: float = 0.05
    mate_drift_sigma_m: float = 0.015  # its error's growth per sqrt(m) of its unconstrained travel
    fit_sigma_m: float = 0.01      # the disc fit's error
    gate: float = 3.0              # innovations beyond this many standard deviations are refused
    min_travel_m: float = 0.3      # only after this much unconstrained travel (less: nothing to fix)
    localised_sigma_m: float = 0.01  # a fully constrained robot's own error
    # A moving teammate's beaconed position is carried forward to the scan along its direction of
    # travel; the carried distance adds this fraction of itself to the teammate's error.
    carried_sigma_frac: float = 0.25


def fit_disc(points: np.ndarray, radius: float, iters: int = 10):
    """Centre of a disc of known ``radius`` from points on its visible arc (robot frame, the sensor at the
    origin): Gauss-Newton on sum (|p - c| - radius)^2, started behind the points' mean by the radius.
    Returns ``(centre (2,), rms residual)`` or None when the points do not pin it."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if len(p) < 3:
        return None
    m = p.mean(axis=0)
    n = float(np.hypot(*m))
    if n < 1e-6:
        return None
    c = m + radius * m / n  # the centre lies behind the arc as seen from the sensor
    px, py = p[:, 0], p[:, 1]
    cx, cy = float(c[0]), float(c[1])
    for _ in range(iters):
        dx, dy = px - cx, py - cy
        r = np.hypot(dx, dy)
        if np.any(r < 1e-9):
            return None
        jx, jy = -dx / r, -dy / r
        e = r - radius
        # the 2 x 2 normal equations in closed form (numpy's SVD and solve per step cost more than the fit)
        a, b, d = float(jx @ jx), float(jx @ jy), float(jy @ jy)
        g0, g1 = float(jx @ e), float(jy @ e)
        half_tr, det = 0.5 * (a + d), a * d - b * b
        spread = math.sqrt(max(half_tr * half_tr - det, 0.0))
        lo, hi = half_tr - spread, half_tr + spread  # H's eigenvalues: its condition number is hi / lo
        if lo <= 0.0 or hi > 1e8 * lo or det == 0.0:
            return None
        sx, sy = -(d * g0 - b * g1) / det, -(a * g1 - b * g0) / det
        cx, cy = cx + sx, cy + sy
        if math.hypot(sx, sy) < 1e-6:
            break
    c = np.array([cx, cy])
    rms = float(np.sqrt(np.mean((np.hypot(*(p - c).T) - radius) ** 2)))
    return c, rms


@dataclass
class MateTrack:
    """What a robot knows about one teammate: the teammate's beacon error ``b`` (beacon minus truth, 2,
    this robot's frame) and the covariance ``P`` (4x4) of [this robot's error (2), b]. The robot's own
    mean error is always 0, because every fix is applied to its estimate at once (an error-state
    filter). Sightings while the robot is fully localised (no weak direction) measure ``b``; sightings
    from a corridor then place the robot along it."""

    b: np.ndarray
    P: np.ndarray
    robot_P: np.ndarray  # this robot's error covariance after the last sighting
    at: tuple


def _robot_cov(weak_dir, travel_m: float, p: MateFixParams) -> np.ndarray:
    floor = p.localised_sigma_m ** 2 * np.eye(2)
    if weak_dir is None:
        return floor
    u = np.asarray(weak_dir, dtype=np.float64)
    return floor + p.odom_sigma_m ** 2 * travel_m * np.outer(u, u)


def carried_forward(mate, t: float):
    """``mate`` (an ``agents.yielding.Mate``) with its beaconed position carried forward to sim time
    ``t`` at its beaconed speed along its direction of travel."""
    age = max(0.0, t - mate.t_est)
    return dataclasses.replace(mate, x=mate.x + mate.speed * age * math.cos(mate.heading),
                               y=mate.y + mate.speed * age * math.sin(mate.heading))


def carried_var(mate, t: float, p: MateFixParams) -> float:
    """The variance that carrying ``mate``'s position forward to ``t`` adds (0 for a still teammate)."""
    if mate.speed <= p.still_speed:
        return 0.0
    return (p.carried_sigma_frac * mate.speed * max(0.0, t - mate.t_est)) ** 2


def fix_tracked(track: MateTrack | None, pose, weak_dir, travel_m: float, mate_xy, centre_body,
                 mate_travel_m: float, p: MateFixParams | None = None, extra_var: float = 0.0):
    """The robot's position corrected by a teammate seen at many scans (docs/slam.md, "Method", step 7),
    ``centre_body`` its disc centre in the robot's body frame, ``mate_xy`` where its beacon puts it (this
    robot's frame), ``travel_m`` this robot's travel since the matcher last constrained ``weak_dir``,
    ``mate_travel_m`` the teammate's own. A Kalman filter over
    this robot's error (a random walk along the weak direction, growing with its unconstrained travel)
    and the teammate's beacon error (constant while it stands still, walking with its odometry while it
    drives). Fusing each sighting as new evidence would pull the robot onto the teammate's error within
    seconds, since that error is the same at every scan; here later sightings
    carry only what changed since. The robot keeps its place relative to the teammate, and what it
    measured of the teammate's error while it was localised itself places it in a corridor.
    ``extra_var``: the variance of carrying a moving teammate's beacon forward (``carried_var``).
    Returns ``(pose or None, gain, track)``: the robot moves only along ``weak_dir``, and ``gain`` is the
    share of its variance along it that the sighting removed."""
    p = p or MateFixParams()
    Pr = _robot_cov(weak_dir, travel_m, p)
    mate_xy = (float(mate_xy[0]), float(mate_xy[1]))
    if track is None:
        var_b = p.mate_sigma_m ** 2 + p.mate_drift_sigma_m ** 2 * mate_travel_m
        P = np.zeros((4, 4))
        P[:2, :2] = Pr
        P[2:, 2:] = var_b * np.eye(2)
        track = MateTrack(np.zeros(2), P, Pr, mate_xy)
    else:
        P = track.P.copy()
        if np.linalg.eigvalsh(Pr - track.robot_P).min() < -1e-12:
            # the robot's error shrank (a full match) or turned: no longer tied to the teammate's
            P[:2, 2:] = 0.0
            P[2:, :2] = 0.0
        P[:2, :2] = Pr
        moved = math.hypot(mate_xy[0] - track.at[0], mate_xy[1] - track.at[1])
        P[2:, 2:] += p.mate_drift_sigma_m ** 2 * moved * np.eye(2)
        track = MateTrack(track.b, P, Pr, track.at)
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    seen = np.array((x + c * centre_body[0] - s * centre_body[1], y + s * centre_body[0] + c * centre_body[1]))
    z = np.asarray(mate_xy) - seen  # = b - robot error + fit noise
    H = np.hstack([-np.eye(2), np.eye(2)])
    S = H @ track.P @ H.T + (p.fit_sigma_m ** 2 + extra_var) * np.eye(2)
    nu = z - track.b
    if float(nu @ np.linalg.solve(S, nu)) > p.gate ** 2:
        return None, 0.0, track
    K = track.P @ H.T @ np.linalg.inv(S)
    dx = K @ nu
    P = track.P - K @ H @ track.P
    P = 0.5 * (P + P.T)
    new = MateTrack(track.b + dx[2:], P, P[:2, :2].copy(), mate_xy)
    if weak_dir is None or travel_m < p.min_travel_m:
        return None, 0.0, new  # nothing to fix: a measurement of the teammate's error
    u = np.asarray(weak_dir, dtype=np.float64)
    e_r = float(u @ dx[:2])
    before, after = float(u @ Pr @ u), float(u @ P[:2, :2] @ u)
    gain = max(0.0, 1.0 - after / before) if before > 0.0 else 0.0
    return (x - e_r * u[0], y - e_r * u[1], th), gain, new
