"""Every sim-time bound on a robot's progress in one place: when it gives up a goal, waits, or turns back.

The thesis's iteration waits for every robot to reach its goal (Algorithms 6 and 7; Algorithm 7's
fallback is the start pose); it does not say when a robot has failed to. These bounds say so, so that no
goal, wait or detour lasts forever and an iteration always ends. The navigator (agents/navigator.py)
bounds every drive it is given; the behaviour modes (agents/modes.py) bound the hierarchy goal and the
detours between goals. All times are sim time.
"""
from __future__ import annotations

# The hierarchy goal's deadline and each drive's come from the robot's configuration (the scenario's
# ``deadlines`` section, world/scenario.py DeadlinesSpec): goal_deadline and drive_deadline below.

# --- one drive of the navigator (a goal, a refuge, the post, the start, a local frontier), agents/navigator.py
REPLAN_S = 3.0  # replan this often while following: the map grows and may open a shorter way
PLAN_RETRY_S = 1.0  # after a failed plan, try again this soon (the next scans may open the way)
MAX_PLAN_FAILURES = 4  # failed plans in a row before the drive fails (the goal is unreachable on this map)
MAX_BLOCKED = 20  # replans forced by an obstacle the map does not show before the drive fails

# --- the behaviour modes between goals, agents/modes.py
MAP_AFTER_S = 1.0  # the robot maps nothing before this: teammates' beacons (to mask them out) are in by then
LOCAL_AFTER_S = MAP_AFTER_S + 1.0  # an unplaced robot explores on its own from this on: it has a map by then
LOCAL_REPICK_S = 10.0  # an unplaced robot picks a local frontier at most this often (a failed pick waits too)
LOCAL_LINK_LOST_S = 3.0  # exploring unplaced without a route to central this long: back to where it had one
YIELD_WAIT_S = 4.0  # after yielding, the way must stay clear this long before going back
STRANDED_S = 45.0  # idle this long without a route to central (the relay chain never formed): drive back
VIEW_DWELL_S = 3.0  # at a view reached without a route to central (beyond the chain's reach): map, then drive back


def travel_deadline(t: float, distance: float, max_v: float, factor: float, slack_s: float,
                    min_s: float) -> float:
    """Sim time by which a drive of ``distance`` (straight line, m) started at ``t`` must end:
    ``t + max(min_s, factor * distance / max_v + slack_s)``."""
    return t + max(min_s, factor * distance / max_v + slack_s)


def goal_deadline(t: float, distance: float, cfg) -> float:
    """When a hierarchy goal ``distance`` away, chosen at ``t``, completes as failed if not reached
    (``cfg``: the robot's RobotConfig). Yields and replans take time too, hence the floor and slack."""
    return travel_deadline(t, distance, cfg.max_v, cfg.goal_travel_factor, cfg.goal_slack_s, cfg.goal_min_s)


def drive_deadline(t: float, distance: float, cfg) -> float:
    """When the navigator gives up a drive ``distance`` away whose first step is at ``t``."""
    return travel_deadline(t, distance, cfg.max_v, cfg.drive_travel_factor, cfg.drive_slack_s, cfg.drive_min_s)
