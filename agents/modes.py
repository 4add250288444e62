"""The robot's behaviour modes as a state machine: what it drives to around and between hierarchy goals.

The hierarchy (thesis Algorithms 6 and 7) gives a robot a goal; a real team must also share corridors,
lose and regain links, and give up on goals it cannot reach (docs/algorithms.md). Each tick the robot
gathers the facts (``Tick``) and asks ``Modes.before_nav``: the mode to be in, where the navigator should
drive (``Decision.retarget``) and what to do (``Act``). When that is "navigate", it steps the navigator
and hands its status to ``Modes.after_nav``, which ends the drive. This module reads no map and no radio:
finding a refuge or a local frontier is asked of callbacks, and only when a transition needs one.

Transitions, in the order ``before_nav`` checks them (at most one fires per tick; the order matters):

1. standing in a moving teammate's way in GOAL, IDLE, RETURN or WAIT, with a refuge: YIELD to it;
   without one, only 3 may fire (a robot cut off still regroups, which clears the way);
2. WAIT and the way clear for ``YIELD_WAIT_S``: resume, to GOAL if it has a goal, else RETURN to the post;
3. IDLE without a route to central for ``STRANDED_S``: REGROUP, back toward the start, near the source
   (what Algorithm 7's fallback sends a robot to when nothing qualifies; here no frontier list can arrive);
   after a view goal (a place to see from, not to hold) reached without a route, ``VIEW_DWELL_S`` after
   it ended: the view's map is made, and its completion reaches central only once the robot is back in
   reach, so standing out there longer only keeps the team waiting;
4. IDLE, not placed by central, linked, and ``LOCAL_REPICK_S`` since the last pick: LOCAL, to a frontier
   of its own map near where it last had a route;
5. LOCAL without a route for ``LOCAL_LINK_LOST_S``: RETURN to where it last had one;
6. REGROUP and a route to central again: IDLE, where it stands, and that spot is its post from now on (the
   post it had lies beyond the route; after yielding it goes back to where the route is). A regroup drive
   that ends still without a route (at the start, or the start unreachable on its map) leaves it IDLE, and
   transition 3 waits ``STRANDED_S`` from then before it regroups again.

Then a GOAL past its deadline completes as failed, so that the iteration ends and central can drop the
goal's frontier (docs/algorithms.md "Goals, and what a robot does between them"). ``after_nav``, when
the navigator's drive ends (arrived or failed): YIELD becomes WAIT, RETURN, REGROUP and LOCAL become
IDLE, and GOAL completes as arrived or failed and becomes IDLE at the post (where it completed). One
exception: a RETURN to the post that ends without a route to central, when the robot had one as it left
the post to yield, becomes REGROUP at once. The navigator stops within its goal tolerance (0.25 m), and a
relay post is planned only 0.1 m inside the radio range, so the spot it stops at can lie beyond the
route; standing there for ``STRANDED_S`` and regrouping then let two robots cut each other off in turn
for good (office, 2 robots at 2 m, seed 2: 2100 s of sim time, the run capped). A new
goal from the hierarchy (``assign``) puts the robot in GOAL from any mode. Time is sim time; the bounds
are agents/deadlines.py.
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import Enum
from typing import Callable, Optional

from agents.deadlines import LOCAL_AFTER_S, LOCAL_LINK_LOST_S, LOCAL_REPICK_S, STRANDED_S, VIEW_DWELL_S, YIELD_WAIT_S

XY = tuple[float, float]
START: XY = (0.0, 0.0)  # the robot's start pose in its own frame: near the source, where the chain begins


class Mode(Enum):
    IDLE = "idle"  # between goals, standing still: at its post, or where a detour ended
    GOAL = "goal"  # driving to the hierarchy goal
    YIELD = "yield"  # driving to a refuge out of a teammate's way (goal or not)
    WAIT = "wait"  # at the refuge, until the way has stayed clear
    RETURN = "return"  # back to the post after yielding, or (unplaced) back inside the radio link
    REGROUP = "regroup"  # cut off from central: toward the start until a route appears
    LOCAL = "local"  # not placed by central: to a frontier of its own map, near the radio link


YIELDS_FROM = (Mode.GOAL, Mode.IDLE, Mode.RETURN, Mode.WAIT)  # a robot already yielding or on a detour does not
DRIVE_ENDED = ("arrived", "failed")  # the navigator's statuses that end a drive


class Act(Enum):
    NAVIGATE = "navigate"  # step the navigator, then ask ``after_nav``
    DRIVE = "drive"  # drive the navigator's command
    STOP = "stop"  # stand still
    ARRIVED = "arrived"  # complete the hierarchy goal as arrived, and stand still
    FAILED = "failed"  # complete the hierarchy goal as failed, and stand still


@dataclass(frozen=True)
class Tick:
    """The facts of one tick that the modes depend on."""

    t: float  # sim time
    xy: XY  # the robot's position estimate, its own frame
    linked: bool  # it has a route to central now
    blocking: bool  # it stands in a moving teammate's way (agents.yielding.in_the_way)
    placed: bool  # central has placed it (it knows its transform to the common frame)


@dataclass(frozen=True)
class Decision:
    """The outcome of a tick: the mode now, the navigator's new drive, and what to do."""

    mode: Mode
    act: Act
    retarget: bool = False  # the navigator's drive changes: stop it, and start one to ``goal`` if set
    goal: Optional[XY] = None


class Modes:
    """One robot's mode and the timers its transitions read. Deterministic; no map, radio or clock."""

    def __init__(self):
        self.mode = Mode.IDLE
        self.goal: Optional[XY] = None  # the hierarchy goal (own frame) until it completes
        self.goal_deadline = 0.0  # when the hierarchy goal completes as failed (agents.deadlines.goal_deadline)
        self.goal_is_view = False  # the hierarchy goal is a view: a place to see from, not to hold
        self.turn_back_at: Optional[float] = None  # after a view ended: when to drive back if still cut off
        self.home: XY = START  # its post: where it completed its last goal
        self.last_linked: XY = START  # where it last had a route to central
        self.no_route_since: Optional[float] = None  # since when it has had no route to central
        self.clear_since = 0.0  # in WAIT: when the way was last blocked
        self.linked_at_yield = False  # it had a route to central when it last left its post to yield
        self.returning_to_linked_post = False  # in RETURN: back to a post it left with a route
        self.next_local_t = 0.0  # unplaced: when it may pick a local frontier again
        self.regroup_again_at: Optional[float] = None  # a regroup ended still cut off: not again before this
        self._retarget = False
        self._goal: Optional[XY] = None

    @property
    def has_goal(self) -> bool:
        return self.goal is not None

    def assign(self, goal: XY, deadline: float, view: bool = False) -> None:
        """A new goal from the hierarchy: drive to it (the caller gives it to the navigator) by ``deadline``.
        ``view``: it is a place to see from (mapcore.post_kinds.VIEW), not a post to hold."""
        self.mode = Mode.GOAL
        self.goal = goal
        self.goal_deadline = deadline
        self.goal_is_view = view
        self.turn_back_at = None

    def before_nav(self, tick: Tick, find_refuge: Callable[[], Optional[XY]],
                   find_local_goal: Callable[[XY], Optional[XY]]) -> Decision:
        """This tick's transitions (module docstring, 1 to 6, then the goal deadline) and what to do:
        NAVIGATE, STOP or FAILED. ``find_refuge()``: a refuge out of the teammates' way, or None;
        ``find_local_goal(anchor)``: a frontier of the robot's own map near ``anchor``, or None."""
        t = tick.t
        self._note_link(tick)
        if tick.blocking and self.mode in YIELDS_FROM:
            spot = find_refuge()
            if spot is not None:
                if self.mode is Mode.IDLE:  # leaving the post (a yield from a detour keeps what the post had)
                    self.linked_at_yield = tick.linked
                self._enter(Mode.YIELD, spot)
            elif self.mode is Mode.IDLE and self._cut_off(t):
                # Nowhere to give way and cut off: standing still would block the teammate for good (two
                # robots cut off face to face in a hallway, each waiting on the other); going back toward
                # the start is what both want, and it clears the way.
                self._enter(Mode.REGROUP, START)
        elif self.mode is Mode.WAIT and t - self.clear_since > YIELD_WAIT_S:
            self._resume()
        elif self.mode is Mode.IDLE and self._cut_off(t):
            self._enter(Mode.REGROUP, START)
        elif (self.mode is Mode.IDLE and not tick.placed and self.no_route_since is None
              and t >= self.next_local_t and t >= LOCAL_AFTER_S):
            self.next_local_t = t + LOCAL_REPICK_S
            goal = find_local_goal(self.last_linked)
            if goal is not None:
                self._enter(Mode.LOCAL, goal)
        if self.mode is Mode.LOCAL and self.unlinked_for(t) > LOCAL_LINK_LOST_S:
            self._enter(Mode.RETURN, self.last_linked)
        if self.mode is Mode.REGROUP and self.no_route_since is None:
            self.home = tick.xy
            self._enter(Mode.IDLE)
        if self.mode is Mode.GOAL and t > self.goal_deadline:
            self._finish_goal(tick.xy, t)
            return self._decide(Act.FAILED)
        if self.mode in (Mode.WAIT, Mode.IDLE):
            if tick.blocking and self.mode is Mode.WAIT:
                self.clear_since = t
            return self._decide(Act.STOP)
        return self._decide(Act.NAVIGATE)

    def after_nav(self, status: str, t: float, xy: XY) -> Decision:
        """After the navigator's step (status idle | planning | following | arrived | failed): DRIVE while
        the drive goes on; when it ends, the mode's next one (module docstring) and STOP, ARRIVED or FAILED."""
        if status not in DRIVE_ENDED:
            return self._decide(Act.DRIVE)
        if self.mode is Mode.YIELD:
            self._enter(Mode.WAIT)
            self.clear_since = t
            return self._decide(Act.STOP)
        if self.mode is Mode.GOAL:
            self._finish_goal(xy, t)
            return self._decide(Act.ARRIVED if status == "arrived" else Act.FAILED)
        if self.mode is Mode.RETURN and self.returning_to_linked_post and self.no_route_since is not None:
            self._enter(Mode.REGROUP, START)  # the post as reached is beyond the route (module docstring)
            return self._decide(Act.STOP)
        if self.mode is Mode.REGROUP and self.no_route_since is not None:
            # Back at the start (or it cannot get there) and still cut off: stand for STRANDED_S before
            # the next regroup. Regrouping again at once replanned every tick (campus, 30 robots: up to
            # 5600 regroups of one robot in 3450 s of sim time, each a plan over the whole map).
            self.regroup_again_at = t + STRANDED_S
        self._enter(Mode.IDLE)  # a return, regroup or local drive is over, reached or not
        return self._decide(Act.STOP)

    def _cut_off(self, t: float) -> bool:
        """Transition 3: idle without a route for STRANDED_S, or VIEW_DWELL_S after a view without one."""
        if self.no_route_since is None:
            return False
        if self.regroup_again_at is not None and t <= self.regroup_again_at:
            return False
        return self.unlinked_for(t) > STRANDED_S or (self.turn_back_at is not None and t > self.turn_back_at)

    def unlinked_for(self, t: float) -> float:
        """How long it has had no route to central (0 while it has one)."""
        return 0.0 if self.no_route_since is None else t - self.no_route_since

    def _note_link(self, tick: Tick) -> None:
        if tick.linked:
            self.no_route_since = None
            self.last_linked = tick.xy
            self.turn_back_at = None  # in reach after the view: it stays, as at any post
            self.regroup_again_at = None
        elif self.no_route_since is None:
            self.no_route_since = tick.t

    def _resume(self) -> None:
        """After yielding: back to the goal, or back to the post."""
        if self.has_goal:
            self._enter(Mode.GOAL, self.goal)
        else:
            self._enter(Mode.RETURN, self.home)
            self.returning_to_linked_post = self.linked_at_yield

    def _finish_goal(self, xy: XY, t: float) -> None:
        """The hierarchy goal completes here at ``t``: this is the robot's post until the next goal."""
        if self.goal_is_view:
            self.turn_back_at = t + VIEW_DWELL_S
        self.goal = None
        self.home = xy
        self._enter(Mode.IDLE)

    def _enter(self, mode: Mode, goal: Optional[XY] = None) -> None:
        """Switch to ``mode``; the navigator stops its drive and starts one to ``goal`` if given."""
        self.mode = mode
        self.returning_to_linked_post = False
        if mode is Mode.REGROUP:
            self.turn_back_at = None  # turned back: the view's wait is over
        self._retarget = True
        self._goal = goal

    def _decide(self, act: Act) -> Decision:
        d = Decision(self.mode, act, self._retarget, self._goal)
        self._retarget, self._goal = False, None
        return d
