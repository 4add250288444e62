"""Every sim-time bound on a robot's progress in one place: when it gives up a goal, waits, or turns back.

The thesis's iteration waits for every robot to reach its goal (Algorithms 6 and 7; Algorithm 7's
fallback is the start pose); it does not say when a robot has failed to. These bounds say so, so that no
goal, wait or detour lasts forever and an iteration always ends. The navigator (agents/navigator.py)
bounds every drive it is given; the behaviour modes (agents/modes.py) bound the hierarchy goal and the
detours between goals. All times are sim time.
"""
from __future__ import annotations

# --- the hierarchy goal (from central's frontier list), agents/modes.py
GOAL_MIN_S = 120.0  # a goal gets at least this long, however close: yields and replans take time too
GOAL_SLACK_S = 60.0  # added to the travel allowance: time to plan, turn on the spot and give way
GOAL_TRAVEL_FACTOR = 4.0  # times the straight-line time at top speed: paths wind around walls

# --- one drive of the navigator (a goal, a refuge, the post, the start, a local frontier), agents/navigator.py
DRIVE_MIN_S = 60.0  # a drive gets at least this long, however close
DRIVE_SLACK_S = 30.0  # added to the travel allowance
DRIVE_TRAVEL_FACTOR = 4.0  # times the straight-line time at top speed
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


def travel_deadline(t: float, distance: float, max_v: float, factor: float, slack_s: float,
                    min_s: float) -> float:
    """Sim time by which a drive of ``distance`` (straight line, m) started at ``t`` must end:
    ``t + max(min_s, factor * distance / max_v + slack_s)``."""
    return t + max(min_s, factor * distance / max_v + slack_s)


def goal_deadline(t: float, distance: float, max_v: float) -> float:
    """When a hierarchy goal ``distance`` away, chosen at ``t``, completes as failed if not reached."""
    return travel_deadline(t, distance, max_v, GOAL_TRAVEL_FACTOR, GOAL_SLACK_S, GOAL_MIN_S)


def drive_deadline(t: float, distance: float, max_v: float) -> float:
    """When the navigator gives up a drive ``distance`` away whose first step is at ``t``."""
    return travel_deadline(t, distance, max_v, DRIVE_TRAVEL_FACTOR, DRIVE_SLACK_S, DRIVE_MIN_S)
