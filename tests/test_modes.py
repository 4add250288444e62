"""The robot's behaviour modes (agents/modes.py) as pure transitions: no Zenoh, no map, no navigator."""
import dataclasses

import pytest

from agents import deadlines
from agents.deadlines import LOCAL_AFTER_S, LOCAL_LINK_LOST_S, LOCAL_REPICK_S, STRANDED_S, VIEW_DWELL_S, YIELD_WAIT_S
from agents.modes import START, Act, Mode, Modes, Tick

REFUGE = (2.0, 3.0)
FRONTIER = (1.5, -1.0)
GOAL = (5.0, 1.0)


def _robot_config(**changes):
    """A RobotConfig with the scenario's default deadlines."""
    from protocol.messages import RobotConfig
    from world.scenario import DeadlinesSpec

    base = RobotConfig(1, 0.2, 0.26, 1.82, 360, 3.5, 0.1, True, 5.0, **dataclasses.asdict(DeadlinesSpec()))
    return dataclasses.replace(base, **changes)


def facts(t, xy=(1.0, 1.0), linked=True, blocking=False, placed=True):
    return Tick(t, xy, linked, blocking, placed)


def no_refuge():
    return None


def no_frontier(anchor):
    return None


def tick(m, t, refuge=no_refuge, local=no_frontier, **kw):
    return m.before_nav(facts(t, **kw), refuge, local)


def yielded(m, t=10.0, **kw):
    """``m`` after yielding at ``t`` and reaching the refuge (now in WAIT, the way clear since ``t``)."""
    d = tick(m, t, blocking=True, refuge=lambda: REFUGE, **kw)
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.YIELD, Act.NAVIGATE, True, REFUGE)
    d = m.after_nav("arrived", t, REFUGE)
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.WAIT, Act.STOP, True, None)
    return m


def with_goal(t=0.0, deadline=500.0):
    m = Modes()
    m.assign(GOAL, deadline)
    assert m.mode is Mode.GOAL and m.has_goal
    return m


def test_idle_and_linked_stands_still():
    d = tick(Modes(), 10.0)
    assert (d.mode, d.act, d.retarget) == (Mode.IDLE, Act.STOP, False)


def test_goal_drives_until_the_navigator_ends_the_drive():
    m = with_goal()
    d = tick(m, 1.0)
    assert (d.mode, d.act, d.retarget) == (Mode.GOAL, Act.NAVIGATE, False)
    assert m.after_nav("following", 1.0, (1.0, 1.0)).act is Act.DRIVE
    assert m.after_nav("planning", 1.1, (1.0, 1.0)).act is Act.DRIVE


@pytest.mark.parametrize("status, act", [("arrived", Act.ARRIVED), ("failed", Act.FAILED)])
def test_goal_completes_as_the_drive_ends_and_that_spot_is_the_post(status, act):
    m = with_goal()
    d = m.after_nav(status, 20.0, (4.9, 1.1))
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.IDLE, act, True, None)
    assert not m.has_goal and m.home == (4.9, 1.1)


def test_goal_deadline_fails_the_goal():
    m = with_goal(deadline=100.0)
    assert tick(m, 100.0).act is Act.NAVIGATE  # the deadline itself is still in time
    d = tick(m, 100.5, xy=(3.0, 0.0))
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.IDLE, Act.FAILED, True, None)
    assert not m.has_goal and m.home == (3.0, 0.0)


def test_goal_deadline_follows_the_distance():
    cfg = _robot_config(max_v=0.2)
    assert deadlines.goal_deadline(10.0, 1.0, cfg) == 10.0 + 120.0
    assert deadlines.goal_deadline(10.0, 40.0, cfg) == 10.0 + 4.0 * 40.0 / 0.2 + 60.0
    assert deadlines.drive_deadline(10.0, 1.0, cfg) == 10.0 + 60.0
    assert deadlines.drive_deadline(10.0, 40.0, cfg) == 10.0 + 4.0 * 40.0 / 0.2 + 30.0
    tight = dataclasses.replace(cfg, goal_min_s=5.0, goal_slack_s=1.0, goal_travel_factor=1.0)
    assert deadlines.goal_deadline(10.0, 2.0, tight) == 10.0 + 2.0 / 0.2 + 1.0


@pytest.mark.parametrize("start", ["idle", "goal", "return", "wait"])
def test_yield_when_blocked(start):
    m = with_goal() if start == "goal" else Modes()
    if start == "return":
        yielded(m)
        assert tick(m, 10.0 + YIELD_WAIT_S + 0.1).mode is Mode.RETURN
    elif start == "wait":
        yielded(m)
    d = tick(m, 30.0, blocking=True, refuge=lambda: REFUGE)
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.YIELD, Act.NAVIGATE, True, REFUGE)


@pytest.mark.parametrize("mode", [Mode.YIELD, Mode.REGROUP, Mode.LOCAL])
def test_no_yield_while_yielding_or_on_a_detour(mode):
    m = Modes()
    m.mode = mode
    asked = []
    d = tick(m, 30.0, blocking=True, linked=mode is not Mode.REGROUP, refuge=lambda: asked.append(1) or REFUGE)
    assert d.mode is mode and d.act is Act.NAVIGATE and not asked


def test_blocked_without_a_refuge_stays_put():
    m = Modes()
    d = tick(m, 30.0, blocking=True)
    assert (d.mode, d.act, d.retarget) == (Mode.IDLE, Act.STOP, False)


def test_cut_off_and_blocked_without_a_refuge_still_regroups():
    """House, 2 robots at 2 m, seed 1: both robots cut off, face to face in the 1 m hallway. Robot 2 drove
    back toward its start and failed on robot 1 in its way; robot 1, blocking a moving teammate with no
    refuge, stood still, never regrouped, and the run waited 2600 s for the sim-time cap."""
    m = Modes()
    tick(m, 100.0, linked=False, blocking=True)
    assert tick(m, 100.0 + STRANDED_S, linked=False, blocking=True).mode is Mode.IDLE
    d = tick(m, 100.0 + STRANDED_S + 0.1, linked=False, blocking=True)
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.REGROUP, Act.NAVIGATE, True, START)


def test_wait_after_the_refuge_until_the_way_stays_clear():
    m = yielded(Modes(), t=10.0)
    assert tick(m, 10.0 + YIELD_WAIT_S).mode is Mode.WAIT  # exactly YIELD_WAIT_S: not yet
    assert tick(m, 12.0, blocking=True).act is Act.STOP  # blocked again (no refuge): the wait restarts
    assert tick(m, 12.0 + YIELD_WAIT_S).mode is Mode.WAIT
    assert tick(m, 12.0 + YIELD_WAIT_S + 0.1).mode is not Mode.WAIT


def test_wait_even_if_the_refuge_was_not_reached():
    m = Modes()
    tick(m, 10.0, blocking=True, refuge=lambda: REFUGE)
    assert m.after_nav("failed", 11.0, (1.0, 1.0)).mode is Mode.WAIT


def test_resume_to_the_goal():
    m = yielded(with_goal())
    d = tick(m, 10.0 + YIELD_WAIT_S + 0.1)
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.GOAL, Act.NAVIGATE, True, GOAL)


def test_resume_to_the_post():
    m = with_goal()
    m.after_nav("arrived", 5.0, (4.0, 1.0))  # the post
    yielded(m, t=10.0)
    d = tick(m, 10.0 + YIELD_WAIT_S + 0.1)
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.RETURN, Act.NAVIGATE, True, (4.0, 1.0))
    d = m.after_nav("arrived", 20.0, (4.0, 1.0))
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.IDLE, Act.STOP, True, None)


def test_back_at_a_post_left_with_a_route_and_without_one_now_regroups_at_once():
    # the navigator stops within its tolerance of the post, which can lie beyond the route (module docstring)
    m = with_goal()
    m.after_nav("arrived", 5.0, (4.0, 1.0))
    yielded(m, t=10.0)  # left the post with a route
    tick(m, 11.0, linked=False)  # the refuge is beyond it
    d = tick(m, 10.0 + YIELD_WAIT_S + 0.1, linked=False)
    assert (d.mode, d.goal) == (Mode.RETURN, (4.0, 1.0))
    d = m.after_nav("arrived", 20.0, (4.0, 1.2))
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.REGROUP, Act.STOP, True, START)
    assert tick(m, 20.1, linked=False).act is Act.NAVIGATE  # toward the start, before STRANDED_S is up
    d = tick(m, 24.0, xy=(3.7, 1.0))  # the route is back
    assert (d.mode, d.act) == (Mode.IDLE, Act.STOP)


def test_back_at_a_post_left_without_a_route_waits_as_before():
    # cut off already at the post (a relay ahead of it not there yet): no reason to give up the post early
    m = with_goal()
    m.after_nav("arrived", 5.0, (4.0, 1.0))
    tick(m, 9.0, linked=False)
    yielded(m, t=10.0, linked=False)
    tick(m, 10.0 + YIELD_WAIT_S + 0.1, linked=False)
    d = m.after_nav("arrived", 20.0, (4.0, 1.0))
    assert (d.mode, d.act) == (Mode.IDLE, Act.STOP)
    assert tick(m, 9.0 + STRANDED_S, linked=False).mode is Mode.IDLE
    assert tick(m, 9.0 + STRANDED_S + 0.1, linked=False).mode is Mode.REGROUP


def test_where_the_route_came_back_is_the_post_to_return_to():
    m = with_goal()
    m.after_nav("arrived", 5.0, (4.0, 1.0))  # a post beyond the route
    tick(m, 6.0, linked=False)
    assert tick(m, 6.0 + STRANDED_S + 0.1, linked=False).mode is Mode.REGROUP
    assert tick(m, 60.0, xy=(3.0, 1.0)).mode is Mode.IDLE  # the route is back here
    yielded(m, t=70.0)
    d = tick(m, 70.0 + YIELD_WAIT_S + 0.1)
    assert (d.mode, d.goal) == (Mode.RETURN, (3.0, 1.0))


def test_resume_past_the_goal_deadline_fails_the_goal():
    m = yielded(with_goal(deadline=12.0))
    d = tick(m, 10.0 + YIELD_WAIT_S + 0.1)
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.IDLE, Act.FAILED, True, None)


def test_regroup_when_stranded():
    m = Modes()
    assert tick(m, 100.0, linked=False).mode is Mode.IDLE  # the route is gone from here on
    assert tick(m, 100.0 + STRANDED_S, linked=False).mode is Mode.IDLE
    d = tick(m, 100.0 + STRANDED_S + 0.1, linked=False)
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.REGROUP, Act.NAVIGATE, True, START)


def test_a_view_reached_without_a_route_turns_back_after_the_dwell():
    # an excursion: the route went while driving out; the view's map is made on arrival
    m = Modes()
    m.assign(GOAL, 500.0, view=True)
    tick(m, 30.0, linked=False)
    m.after_nav("arrived", 60.0, GOAL)
    assert tick(m, 60.0 + VIEW_DWELL_S, linked=False).mode is Mode.IDLE  # exactly the dwell: not yet
    d = tick(m, 60.0 + VIEW_DWELL_S + 0.1, linked=False)
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.REGROUP, Act.NAVIGATE, True, START)
    assert 60.0 + VIEW_DWELL_S + 0.1 - 30.0 < STRANDED_S  # sooner than a post held cut off


def test_a_relay_post_reached_without_a_route_waits_for_the_chain():
    m = Modes()
    m.assign(GOAL, 500.0)  # not a view: a post to hold
    tick(m, 30.0, linked=False)
    m.after_nav("arrived", 60.0, GOAL)
    assert tick(m, 30.0 + STRANDED_S, linked=False).mode is Mode.IDLE
    assert tick(m, 30.0 + STRANDED_S + 0.1, linked=False).mode is Mode.REGROUP


def test_a_view_in_reach_is_held_even_if_the_route_goes_later():
    m = Modes()
    m.assign(GOAL, 500.0, view=True)
    m.after_nav("arrived", 60.0, GOAL)
    assert tick(m, 61.0).mode is Mode.IDLE  # in reach at the view
    tick(m, 70.0, linked=False)  # a relay moved away
    assert tick(m, 70.0 + VIEW_DWELL_S + 1.0, linked=False).mode is Mode.IDLE
    assert tick(m, 70.0 + STRANDED_S + 0.1, linked=False).mode is Mode.REGROUP


def test_no_regroup_with_a_goal():
    m = with_goal(deadline=1e9)
    tick(m, 100.0, linked=False)
    assert tick(m, 100.0 + STRANDED_S + 1.0, linked=False).mode is Mode.GOAL


def test_regroup_ends_when_the_route_is_back():
    m = Modes()
    tick(m, 100.0, linked=False)
    tick(m, 100.0 + STRANDED_S + 0.1, linked=False)
    assert tick(m, 150.0, linked=False).act is Act.NAVIGATE
    d = tick(m, 151.0)
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.IDLE, Act.STOP, True, None)


def test_regroup_ends_at_the_start_even_without_a_route():
    m = Modes()
    tick(m, 100.0, linked=False)
    tick(m, 100.0 + STRANDED_S + 0.1, linked=False)
    d = m.after_nav("arrived", 160.0, START)
    assert (d.mode, d.act, d.retarget) == (Mode.IDLE, Act.STOP, True)


def test_a_regroup_ended_without_a_route_waits_before_the_next():
    """At the start (or unable to reach it) and still cut off, the robot stands for STRANDED_S rather than
    regroup again at once: before, it replanned every tick (campus, 30 robots: 5600 regroups of one robot)."""
    m = Modes()
    tick(m, 100.0, linked=False)
    tick(m, 100.0 + STRANDED_S + 0.1, linked=False)
    m.after_nav("failed", 160.0, (3.0, 3.0))  # the start is unreachable on its map
    for t in (160.1, 161.0, 160.0 + STRANDED_S):
        d = tick(m, t, linked=False)
        assert (d.mode, d.act) == (Mode.IDLE, Act.STOP)
    d = tick(m, 160.0 + STRANDED_S + 0.1, linked=False)
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.REGROUP, Act.NAVIGATE, True, START)


def test_a_route_found_after_a_regroup_resets_its_wait():
    m = Modes()
    tick(m, 100.0, linked=False)
    tick(m, 100.0 + STRANDED_S + 0.1, linked=False)
    m.after_nav("arrived", 160.0, START)
    tick(m, 170.0)  # a route again: its post from now on
    tick(m, 171.0, linked=False)  # and gone again
    assert tick(m, 171.0 + STRANDED_S, linked=False).mode is Mode.IDLE
    assert tick(m, 171.0 + STRANDED_S + 0.1, linked=False).mode is Mode.REGROUP


def test_local_explore_when_unplaced():
    m = Modes()
    anchors = []
    tick(m, 1.0, xy=(0.5, 0.0), placed=False)  # linked here
    d = tick(m, LOCAL_AFTER_S, xy=(0.6, 0.0), placed=False, local=lambda a: anchors.append(a) or FRONTIER)
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.LOCAL, Act.NAVIGATE, True, FRONTIER)
    assert anchors == [(0.6, 0.0)]  # near where it last had a route: here
    d = m.after_nav("arrived", 5.0, FRONTIER)
    assert (d.mode, d.act) == (Mode.IDLE, Act.STOP)


def test_local_explore_waits_for_the_map_and_between_picks():
    m = Modes()
    asked = []

    def pick(anchor):
        asked.append(anchor)
        return None

    tick(m, LOCAL_AFTER_S - 0.1, placed=False, local=pick)
    assert asked == []
    tick(m, LOCAL_AFTER_S, placed=False, local=pick)  # nothing to explore: no pick until LOCAL_REPICK_S on
    tick(m, LOCAL_AFTER_S + LOCAL_REPICK_S - 0.1, placed=False, local=pick)
    assert len(asked) == 1
    d = tick(m, LOCAL_AFTER_S + LOCAL_REPICK_S, placed=False, local=lambda a: FRONTIER)
    assert d.mode is Mode.LOCAL


def test_no_local_explore_when_placed_or_unlinked():
    asked = []
    assert tick(Modes(), 5.0, local=lambda a: asked.append(a) or FRONTIER).mode is Mode.IDLE
    assert tick(Modes(), 5.0, linked=False, placed=False, local=lambda a: asked.append(a) or FRONTIER).mode \
        is Mode.IDLE
    assert asked == []


def test_return_when_local_loses_the_link():
    m = Modes()
    tick(m, 5.0, xy=(0.5, 0.5), placed=False, local=lambda a: FRONTIER)
    tick(m, 6.0, xy=(1.0, 0.0), placed=False, linked=False)  # the route drops here
    assert tick(m, 6.0 + LOCAL_LINK_LOST_S, xy=(1.2, -0.5), placed=False, linked=False).mode is Mode.LOCAL
    d = tick(m, 6.0 + LOCAL_LINK_LOST_S + 0.1, xy=(1.3, -0.6), placed=False, linked=False)
    assert (d.mode, d.act, d.retarget, d.goal) == (Mode.RETURN, Act.NAVIGATE, True, (0.5, 0.5))
    d = m.after_nav("arrived", 12.0, (0.5, 0.5))
    assert (d.mode, d.act) == (Mode.IDLE, Act.STOP)


@pytest.mark.parametrize("mode", list(Mode))
def test_a_new_goal_wins_over_any_mode(mode):
    m = Modes()
    m.mode = mode
    m.assign(GOAL, 100.0)
    assert m.mode is Mode.GOAL and m.goal == GOAL and m.goal_deadline == 100.0
