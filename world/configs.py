"""What the world tells each node at startup, and the scenario as the command line overrides it.

Shared by the world process (its config queryable) and the in-process runner, so both give central and
the robots exactly the same configuration.
"""
from __future__ import annotations

import dataclasses
import math

from protocol.messages import MissionConfig, RobotConfig


def mission_config(scenario, world) -> MissionConfig:
    """What central is told. With feature merging it knows only the anchor robot's start pose (robot 1
    leaves from the station, whose place it knows); the others' poses it must find from their maps."""
    starts = {i: tuple(p) for i, p in enumerate(scenario.start_poses, start=1)}
    if scenario.merge == "features":
        anchor = min(starts)
        starts = {anchor: starts[anchor]}
    h = scenario.hierarchy
    return MissionConfig(tuple(scenario.source), sorted(world.robots), starts, scenario.radio.range_m,
                         scenario.limits.max_iterations, scenario.limits.max_sim_time_s,
                         scenario.frontiers.min_size_cells, scenario.robot.radius, scenario.merge, world.dt, h.w_r,
                         h.w_n, h.max_frontier_points, h.gather_wait_s, h.end_streak, h.iteration_timeout_s,
                         max_map_side_m(scenario), h.lost_after_s, h.lost_wait_s, h.missing_wait_s, h.policy,
                         scenario.lidar.range_max, bool(scenario.radio.occlusion))


def max_map_side_m(scenario) -> float:
    """The widest map a robot or central can honestly send: the building's diagonal (a map frame may be
    rotated against it) plus a lidar range beyond each side and a metre of margin each way."""
    rows, cols = scenario.grid.shape
    res = scenario.meta.resolution
    return round(math.hypot(rows * res, cols * res) + 2.0 * scenario.lidar.range_max + 2.0, 3)


def robot_config(scenario, world, robot: int) -> RobotConfig:
    """What robot ``robot`` is told: its hardware, whether it may take position fixes from teammates, and
    its deadlines."""
    return RobotConfig(robot, scenario.robot.radius, scenario.robot.max_v, scenario.robot.max_w,
                       scenario.lidar.beams, scenario.lidar.range_max, world.dt, scenario.slam.teammate_fixes,
                       scenario.hierarchy.lost_after_s, **dataclasses.asdict(scenario.deadlines))


def with_overrides(scenario, args):
    """``scenario`` with what the command line overrides: the caps, the merge mode, teammate fixes."""
    limits = scenario.limits
    if args.max_sim_time is not None:
        limits = dataclasses.replace(limits, max_sim_time_s=args.max_sim_time)
    if args.max_iterations is not None:
        limits = dataclasses.replace(limits, max_iterations=args.max_iterations)
    slam = scenario.slam
    if args.teammate_fixes is not None:
        slam = dataclasses.replace(slam, teammate_fixes=args.teammate_fixes == "on")
    return dataclasses.replace(scenario, limits=limits, merge=args.merge or scenario.merge, slam=slam)
