"""``SlamConfig``: the configuration of a robot's SLAM, whose defaults are what every robot runs.

``PoseTracker(grid)`` is the robot's tracker; the robot sets only what its scenario says (the lidar's
range, teammate fixes on or off). docs/slam.md gives the figures each value was chosen by; the
experiments that were measured and not taken are in its history, not here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from agents.scanmatch import MatchParams


@dataclass(frozen=True)
class SlamConfig:
    range_max: float = 3.5  # m, the lidar's range (the scenario's lidar.range_max): longer beams are not hits
    range_min: float = 0.12  # m, the lidar's minimum range: shorter beams are dropped
    mate_fix: bool = True  # fixes from teammates seen in the scan (agents/matefix.py; scenario slam.teammate_fixes)
    search_xy: float = 0.35  # m, half-width of the correlative search window in x and y
    search_th: float = math.radians(12.0)  # rad, half-width of the search window in heading
    sigma_m: float = 0.05  # m, width of the likelihood field exp(-d^2 / 2 sigma^2)
    face_reach: int = 1  # cells: an occupied cell is a face for a beam direction with free space this close
    insert_dist: float = 0.1  # m of motion since the last insertion before the next scan is mapped
    insert_angle: float = math.radians(5.0)  # rad of turn since the last insertion before the next is mapped
    min_map_cells: int = 40  # occupied cells the field window needs before a scan is matched ("no_map")
    max_skipped_inserts: int = 3  # scans not mapped in a row after a low score or a refused jump
    max_step_m: float = 0.26 * 0.2 + 0.015  # m, an odometry step longer than top speed x scan period is a slip
    max_lateral_m: float = 0.03  # m, an odometry step more sideways than this (plus arc curvature) is a slip
    hold_after_m: float = 0.25  # m travelled without a full match after which explained degenerate scans are held
    hold_min_score: float = 0.75  # a held scan's match score must be at least this (below: new space, mapped)
    match: MatchParams = field(default_factory=MatchParams)  # the scan matcher's tuning
