"""Central's logic, stepped once per sim tick: receive maps, merge, extract frontiers, run iterations.

Thesis 3.4: central merges the local maps, extracts frontier points (Algorithm 5), sends the sorted list
to robot 1 and waits until every robot has completed before the next iteration. It ends the run when no
frontiers remain, when every robot defaults to its start (Algorithm 7's last case), or at a cap.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from central import featuremerge, greedy_policy
from central.merge import merge_known
from central.planning import frontier_points
from central.replan import Plan, replan
from central.tree_policy import TreePolicy
from mapcore.relay_tree import EXCURSION_WORTH, HOLD, VIEW
from protocol import keys
from mapcore.grid import UNKNOWN, GridMeta
from protocol.codec import FrameError, RejectLog, decode, deflate_cells, encode, inflate_map
from protocol.hierarchy import handed_directly
from protocol.messages import (BeaconInfo, ChoiceReport, Completion, End, EvalIteration, EvalMap, EvalPlacement, EvalTeamEvent,
                               FrontierList, Home, MapUpdate, MissionConfig, PassDown, Placement)
from protocol.node import TickInput, TickOutput
from protocol.presence import Presence
from mapcore.poses import compose, wrap_angle
from protocol.routing import Router

log = logging.getLogger("central")
HOME_END = "sent home by the operator"
REACH_END = "no frontier within the team's reach"
# the relay tree's views stop paying when the last STALL_ITERATIONS iterations revealed fewer than
# STALL_CELLS_PER_ITERATION x min_frontier_cells cells between them (office, 1 robot at 4 m: its last 20
# iterations added 0.1 % to the cap, each view looking at cells no reachable place shows). The first time,
# excursions go first from then on (house, 2 robots at 2 m: small views within reach kept the excursion
# down the hallway waiting, and the run ended at 49.5 % of the house); the second time, the run ends.
STALL_ITERATIONS = 5
STALL_CELLS_PER_ITERATION = 2
STALL_END = "the team's views stopped paying"
IDLE_KINDS = ("start", HOLD)  # a robot with nothing to do this iteration (Algorithm 7's last case, or a hold)
GOAL_KINDS = ("direct", "relay", "backup", VIEW)  # goals at a frontier: their failures and visits count


def _goal_key(xy) -> tuple[float, float]:
    """A goal as the key of what its view should reveal (a completion echoes its goal)."""
    return (round(float(xy[0]), 3), round(float(xy[1]), 3))


class Station:
    node_id = 0  # central is node 0 (protocol/snapshot.py checks a saved state against it)
    INITIAL_WAIT_S = 10.0
    SETTLE_TIMEOUT_S = 15.0
    BLACKLIST_M = 0.6  # frontier points this close to a goal failed twice are dropped
    BLACKLIST_TRIES = 2  # failures
    BLACKLIST_VISITS = 3  # arrivals or failures: a frontier that survives three visits cannot be seen

    def __init__(self, mission: MissionConfig, out_dir=None):
        self.m = mission
        self.out_dir = out_dir
        self.rejects = RejectLog("central")
        self.router = Router(0)
        self.maps: dict[int, tuple[np.ndarray, GridMeta, int]] = {}
        self.iteration = 0
        self.state = "initial"
        self.state_t = 0.0
        self.completions: dict[int, Completion] = {}
        self.ended: str | None = None
        self.t = 0.0  # sim time of the last tick
        self.tick = 0
        self.merged = None
        self.map_hops: dict[int, int] = {}
        self.map_sent_t: dict[int, float] = {}  # robot -> sim time its newest accepted map says it was sent
        self.last_order: list[int] = []
        self.plan: Plan | None = None  # what the head of the iteration's current order was handed
        self.chosen: set[tuple[int, int]] = set()  # (revision, robot): who reported its choice this iteration
        # robots not heard for lost_after_s are lost: not waited for, and re-planned around
        self.presence = Presence(0, mission.robots, mission.lost_after_s)
        self.all_start_streak = 0
        self.known_cells: list[int] = []  # known cells of the merged map at the end of each iteration
        self.stalled_at: int | None = None  # index into known_cells when the views first stopped paying
        self.idle = False  # the last iteration had nothing for anyone (every robot defaulted to its start)
        self.tried: list[tuple[float, float]] = []  # frontier goals robots failed to reach
        self.visited: list[tuple[float, float]] = []  # frontier goals robots completed (either way)
        # where each robot's frame sits in the common frame: known start poses, or found by feature
        # matching (then only the anchor's start pose is known: it leaves from the station)
        self.features = mission.merge == "features"
        self.anchor = min(mission.start_poses) if mission.start_poses else min(mission.robots)
        self.transforms: dict[int, tuple] = {}
        self._relative: dict[int, tuple] = {}
        self._next_place_t = 0.0
        self._waiting_for_robots = False
        self.back_at: dict[int, float] = {}  # robot -> when it was last heard again after being lost
        self._next_try_t = 0.0  # no iteration is tried before this (waiting for a returning robot's map)
        self._placement_reported = False
        self._changed = True
        # the operator's "go home" (relaymap ctl home, handed on by the world): asked, then under way
        self.home_asked = False
        self.homed: set[int] = set()  # robots that reported back from their start
        # who goes where (docs/algorithms.md, "Policies"); the relay tree also says what is within reach
        self.tree = TreePolicy(mission.source, mission.range_m, mission.lidar_range_m, mission.robot_radius,
                               mission.min_frontier_cells, mission.occlusion)
        self.expected: dict[tuple[float, float], list] = {}  # a view's goal -> the cells it should reveal
        # views whose completion had not come when their iteration ended (the robot was beyond reach):
        # goal -> (that end's sim time, the cells), and their completions as they come in late
        self.pending_views: dict[tuple[float, float], tuple[float, list]] = {}
        self.late: list[Completion] = []
        self.reach = None  # tree_policy.Reach at the last plan
        if not self.features:
            self._set_transforms({r: tuple(p) for r, p in mission.start_poses.items()})

    def snapshot_due(self) -> bool:
        """Whether this tick changed what a restarted central must know (protocol/snapshot.py): a map, a
        completion, an iteration, a plan or a placement."""
        due, self._changed = self._changed, False
        return due

    def on_home(self, msg: Home) -> None:
        """The operator sent the team home: taken at the next tick (the world sends it just before that
        tick's inputs, so the tick it takes effect in does not depend on wall-clock timing)."""
        if self.ended is None and self.state != "home":
            self.home_asked = True
            self._changed = True

    def resumed(self) -> None:
        """Central was restored from its saved state by a restarted process."""
        self.router.after_restart()
        self.presence.restart()

    def stats(self) -> dict:
        st = dict(self.router.stats)
        st.update(self.router.delivery_stats())
        st["iterations"] = self.iteration
        for r, (_, _, version) in self.maps.items():
            st[f"newest/map/{r}"] = version  # for delivery: versions below it that never came were superseded
        for r, h in self.map_hops.items():
            st[f"map_max_hops_{r}"] = h
        return st

    # ------------------------------------------------------------------ tick

    def step(self, inp: TickInput) -> TickOutput:
        t = inp.t
        self.t = t
        self.tick = inp.tick
        out = TickOutput()
        for f in inp.frames:
            for d in self.router.receive(f, t):
                self._on_payload(d)
        if self.ended is None:
            self._advance(t, out)
        out.frames = self.router.poll(t)
        return out

    def _on_payload(self, d) -> None:
        key = f"radio/rx/0 from {d.origin}"
        if d.ptype == "map":
            msg = self.rejects.decode(key, d.payload, MapUpdate)
            if msg is None:
                return
            if msg.robot != d.origin or msg.robot not in self.m.robots:
                self.rejects.reject(key, "map from a robot not in the mission")
                return
            reason = self._implausible_version(msg)
            if reason is not None:
                self.rejects.reject(key, reason)
                return
            try:
                grid = inflate_map(msg.cells, msg.rows, msg.cols, msg.resolution, self.m.max_map_side_m)
            except FrameError as e:
                self.rejects.reject(key, e.reason)
                return
            old = self.maps.get(msg.robot)
            if old is None or msg.version > old[2]:
                self.maps[msg.robot] = (grid, GridMeta(msg.resolution, msg.origin[0], msg.origin[1]), msg.version)
                self.map_sent_t[msg.robot] = msg.t
                self._changed = True
            self.map_hops[msg.robot] = max(self.map_hops.get(msg.robot, 0), d.hops)
        elif d.ptype == "choice":
            msg = self.rejects.decode(key, d.payload, ChoiceReport)
            if msg is not None and msg.robot == d.origin and msg.iteration == self.iteration:
                self.chosen.add((msg.revision, msg.robot))
                self._changed = True
        elif d.ptype == "completion":
            msg = self.rejects.decode(key, d.payload, Completion)
            if msg is not None and msg.robot == d.origin and msg.kind == "home":
                if self.state == "home":
                    self.homed.add(msg.robot)
                    self._changed = True
            elif (msg is not None and msg.robot == d.origin and msg.iteration == self.iteration
                  and self.state in ("running", "settle")):
                self.completions[msg.robot] = msg
                self._changed = True
            elif (msg is not None and msg.robot == d.origin and msg.iteration <= self.iteration
                  and msg.kind == VIEW and _goal_key(msg.goal) in self.pending_views):
                # after its iteration ended
                self.late.append(msg)
                self._changed = True
        else:
            self.rejects.reject(key, f"unexpected payload type {d.ptype!r}")

    def _implausible_version(self, msg: MapUpdate) -> str | None:
        """Why a map's version (or send time) cannot be a robot's own, or None. A robot numbers its maps
        1, 2, ... and sends at most one a tick, in order: a newer version was sent no earlier than the
        newest accepted one and no later than now, and leads it by no more than the ticks since that one
        was sent. A forged far-ahead version would otherwise shut the robot's real maps out for good."""
        if msg.t > self.t + 1e-6:
            return "map sent after now"
        old = self.maps.get(msg.robot)
        if old is None:
            lead, since = 0, self.t
        else:
            lead, since = old[2], self.t - self.map_sent_t[msg.robot]
            if msg.version > lead and msg.t < self.map_sent_t[msg.robot]:
                return "map sent before the newest one"
        if msg.version > lead + int(round(since / self.m.dt)) + 1:
            return "map version ahead of the clock"
        return None

    # ------------------------------------------------------------------ placement

    PLACE_EVERY_S = 5.0
    PLACEMENT_CHANGE_M = 0.03
    PLACEMENT_CHANGE_RAD = math.radians(0.5)

    def _set_transforms(self, new: dict[int, tuple]) -> None:
        """Adopt new transforms and tell each robot whose transform is new or has moved."""
        for r, T in sorted(new.items()):
            old = self.transforms.get(r)
            if (old is None or math.hypot(T[0] - old[0], T[1] - old[1]) > self.PLACEMENT_CHANGE_M
                    or abs(wrap_angle(T[2] - old[2])) > self.PLACEMENT_CHANGE_RAD):
                self.router.send(r, "placement", encode(Placement({r: tuple(T)})), key="placement")
        self.transforms = dict(new)
        self._placement_reported = False
        self._changed = True

    def _place(self, t: float) -> None:
        """Feature mode: estimate every robot map's transform from the maps alone (central.featuremerge).
        A map that matches nothing stays unplaced and is tried again as it grows; none is guessed."""
        if not self.features or self.anchor not in self.maps:
            return
        self._next_place_t = t + self.PLACE_EVERY_S
        maps = {r: (g, meta) for r, (g, meta, _) in self.maps.items()}
        rel = featuremerge.estimate_transforms(maps, anchor=self.anchor, previous=self._relative)
        self._relative = rel
        base = tuple(self.m.start_poses[self.anchor])
        self._set_transforms({r: compose(base, T) for r, T in rel.items()})
        unplaced = sorted(set(self.maps) - set(rel))
        if unplaced:
            log.info("sim %.1f s: maps of robots %s match nothing yet", t, unplaced)

    def _advance(self, t: float, out: TickOutput) -> None:
        robots = list(self.m.robots)
        if self.features and t >= self._next_place_t and len(self.transforms) < len(robots):
            self._place(t)
        if not self._placement_reported:
            out.publish.append((keys.EVAL_PLACEMENT, encode(EvalPlacement(t, dict(self.transforms)))))
            self._placement_reported = True
        self._watch_team(t, out)
        if self.home_asked:
            self._send_home(t)
        if self.state == "home":
            # every robot is back at its start, or it is time; a robot lost for missing_wait_s is not
            # waited for, one lost more recently most likely is beyond reach (the relay tree sends robots
            # there) and hears "home" once it is back in reach
            awaited = [r for r in self.m.robots
                       if t - self.presence.lost_at.get(r, t) < self.m.missing_wait_s]
            if all(r in self.homed for r in awaited) or t - self.state_t > self.m.iteration_timeout_s:
                missing = sorted(set(awaited) - self.homed)
                if missing:
                    log.warning("robots %s did not report back home within %.0f s", missing,
                                self.m.iteration_timeout_s)
                self._end(t, out, HOME_END)
        elif self.state == "initial":
            ready = len(self.maps) == len(robots) and len(self.transforms) == len(robots)
            if ((ready or t - self.state_t > self.INITIAL_WAIT_S) and self.anchor in self.maps
                    and t >= self._next_try_t):
                self._start_iteration(t, out)
        elif self.state == "running":
            done = all(r in self.completions or self._given_up(r, t) for r in self.last_order)
            if done or t - self.state_t > self.m.iteration_timeout_s:
                if not done:
                    log.warning("iteration %d timed out waiting for robots %s", self.iteration,
                                [r for r in self.last_order if r not in self.completions])
                self._to("settle", t)
        elif self.state == "gather":
            # lost robots are not waited for, unless the team is idle (it had nothing to do): then there
            # is time to wait for them to come back
            awaited = self.m.robots if self.idle else self.presence.present()
            together = all(r in self.transforms and self.router.next_hop(r, t) is not None for r in awaited)
            if together or t - self.state_t > self.m.gather_wait_s:
                self._start_iteration(t, out)
        elif self.state == "settle":
            # the map each robot sent with its completion must be in before the next frontiers
            settled = all(self.maps.get(r, (None, None, -1))[2] >= c.map_version for r, c in self.completions.items())
            if settled or t - self.state_t > self.SETTLE_TIMEOUT_S:
                self._end_iteration(t, out)

    def _send_home(self, t: float) -> None:
        """The operator's "go home": no more iterations; every robot is told over the radio (relayed like
        any frame, so a robot out of reach hears it once it is back in reach) to drive to its start and
        report back; the run ends when every robot has (but one lost for missing_wait_s)."""
        self.home_asked = False
        for r in sorted(self.m.robots):
            self.router.send(r, "home", encode(Home(t)))
        self.homed = set()
        self._to("home", t)
        log.info("sim %.1f s: the operator sent the team home (iteration %d)", t, self.iteration)

    def _merged(self):
        inputs = [(g, meta, self.transforms[r]) for r, (g, meta, _) in sorted(self.maps.items())
                  if r in self.transforms]
        if not inputs:
            return None
        self.merged = merge_known(inputs)
        return self.merged

    def _eval_map(self, t: float, final: bool) -> bytes:
        grid, meta = self.merged
        return encode(EvalMap(self.iteration, t, grid.shape[0], grid.shape[1], meta.resolution,
                              (meta.origin_x, meta.origin_y), deflate_cells(grid), final))

    def _start_iteration(self, t: float, out: TickOutput) -> None:
        if self.iteration >= self.m.max_iterations:
            return self._end(t, out, f"iteration cap {self.m.max_iterations}")
        self._place(t)
        merged = self._merged()
        if merged is None:
            if t < self.m.max_sim_time_s:
                self._to("initial", t)
                return
            return self._end(t, out, "no robot map reached central")
        grid, meta = merged
        # robots central cannot reach now sit this iteration out (they drive back toward the source)
        order = [r for r in sorted(self.m.robots)
                 if r in self.transforms and self.router.next_hop(r, t) is not None]
        if self.m.policy == "thesis":
            points = [p for p in frontier_points(grid, meta, self.m.source, self.m.robot_radius,
                                                 self.m.min_frontier_cells, self.m.max_frontier_points)
                      if not self._blacklisted(p[0], p[1])]
            if not points:
                return self._end(t, out, "no frontiers left")
            poses, kinds = [], []
        else:
            points = []
            if order:
                back = [r for r in order if self.map_sent_t.get(r, -1.0) < self.back_at.get(r, -1.0)]
                if back and t - max(self.back_at[r] for r in back) < self.SETTLE_TIMEOUT_S:
                    # a robot back from beyond reach has not sent a map since: what it saw out there is
                    # not in the merged map yet, and a plan now would send a robot to see it again
                    self._to("initial", t)
                    self._next_try_t = t + 1.0
                    return
                self._settle_views(t, grid, meta)
                stalled = self._stalled() if self.m.policy == "tree" else None
                if stalled:
                    return self._end(t, out, stalled)
                poses, kinds, n_views = self._posts(grid, meta, order, t)
                if n_views == 0 and len(order) == len(self.m.robots):
                    return self._end(t, out, REACH_END if self.m.policy == "tree" else "no frontiers left")
        if not order:
            # every robot is out of reach (beyond the chain, or lost): try again next tick, say so once
            self._to("initial", t)
            if not self._waiting_for_robots:
                log.warning("no robot reachable at sim %.1f s; waiting", t)
            self._waiting_for_robots = True
            return
        self._waiting_for_robots = False
        self.iteration += 1
        self.completions = {}
        self.chosen = set()
        self.last_order = order
        fl = FrontierList(self.iteration, 0, order, self.m.source, self.m.range_m, points,
                          {r: tuple(self.transforms[r]) for r in order}, self.m.w_r, self.m.w_n)
        self._hand(Plan(fl, PassDown(self.iteration, 0, poses, kinds)))
        self._to("running", t)
        if self.m.policy == "thesis":
            log.info("iteration %d: %d frontier points sent to robot %d", self.iteration, len(points), order[0])
        else:
            log.info("iteration %d (%s policy): posts %s sent to robot %d", self.iteration, self.m.policy,
                     dict(zip(order, kinds)), order[0])
        n_goals = len(points) if self.m.policy == "thesis" else sum(1 for k in kinds if k == VIEW)
        out.publish.append((keys.EVAL_ITERATION, encode(EvalIteration(self.iteration, t, n_goals, {}))))

    def _posts(self, grid, meta, order: list[int], t: float):
        """The relay-tree (or greedy) posts of the robots of ``order``: (poses, kinds, views)."""
        robot_xy = [self._robot_xy(r, t) for r in order]
        if self.m.policy == "tree":
            worth = 0.0 if self.stalled_at is not None else EXCURSION_WORTH
            tp = self.tree.plan(grid, meta, robot_xy, self._blacklisted, worth)
            self.reach = tp.reach
            posts = tp.posts
            self.expected = {_goal_key(posts[k].xy): cells for k, cells in tp.expected.items()}
        else:
            posts = greedy_policy.plan(grid, meta, self.m.source, robot_xy, self.m.robot_radius,
                                       self.m.min_frontier_cells, self._blacklisted)
        return [p.xy for p in posts], [p.kind for p in posts], sum(1 for p in posts if p.kind == VIEW)

    def _robot_xy(self, robot: int, t: float) -> tuple[float, float]:
        """Where ``robot`` is (common frame): its newest beacon, else where its last goal was, else its start."""
        heard = self.router.heard.get(robot)
        if heard is not None and heard[0]:
            try:
                info = decode(heard[0], BeaconInfo)
                return (float(info.x), float(info.y))
            except FrameError as e:
                self.rejects.reject(f"beacon from {robot}", e.reason)
        done = self.completions.get(robot)
        if done is not None:
            return (float(done.goal[0]), float(done.goal[1]))
        T = self.transforms[robot]
        return (float(T[0]), float(T[1]))

    def _to(self, state: str, t: float) -> None:
        self.state, self.state_t = state, t
        self._changed = True

    def _hand(self, plan: Plan) -> None:
        """Send ``plan``'s lists to the head of its order (the thesis's hand-down), or, for a plan central
        made (relay tree, greedy), every robot its own post at once (protocol/hierarchy.py)."""
        self.plan = plan
        self._changed = True
        if self.m.policy == "thesis":
            handed = {plan.order[0]: (plan.frontiers, plan.passdown)}
        else:
            handed = handed_directly(plan.frontiers, plan.passdown)
        for robot, (fl, pd) in handed.items():
            self.router.send(robot, "frontiers", encode(fl))
            self.router.send(robot, "passdown", encode(pd))

    def _watch_team(self, t: float, out: TickOutput) -> None:
        """Who is lost or back (protocol/presence.py), reported to the evaluator; with the thesis policy, a
        robot lost in the middle of an iteration it had not completed has the robots below it re-planned
        (central/replan.py)."""
        for e in self.presence.update(self.router.heard, t):
            log.warning("sim %.1f s: robot %d %s", t, e.about, "lost" if e.event == "lost" else "heard again")
            if e.event == "back":
                self.back_at[e.about] = t
            out.publish.append((keys.eval_team(0), encode(EvalTeamEvent(0, t, e.about, e.event, ""))))
            if e.event != "lost" or self.state != "running" or e.about in self.completions or self.plan is None:
                continue
            if self.m.policy != "thesis":
                continue  # every robot was handed its own post: nobody waits on the lost one's lists
            if self._handed_down(e.about):
                continue  # it chose and handed the lists on: the robots below count on it, and it on them
            new = replan(self.plan, e.about, self.presence.lost, set(self.completions))
            if new is None:
                continue
            self._hand(new)
            detail = (f"iteration {self.iteration} revision {new.frontiers.revision}: robots {new.order} "
                      f"handed what robot {e.about} was")
            log.info("sim %.1f s: %s", t, detail)
            out.publish.append((keys.eval_team(0), encode(EvalTeamEvent(0, t, e.about, "replan", detail))))

    def _given_up(self, robot: int, t: float) -> bool:
        """Whether the iteration stops waiting for ``robot``'s completion (it may still come): a lost robot
        that never chose is not waited for; one that chose is most likely out of range on its way to its
        goal, and is waited for ``hierarchy.lost_wait_s`` after it was found lost."""
        if robot not in self.presence.lost:
            return False
        chose = any(r == robot for _, r in self.chosen)
        return not chose or t - self.presence.lost_at[robot] >= self.m.lost_wait_s

    def _handed_down(self, robot: int) -> bool:
        """Whether ``robot`` handed the current plan's lists on: it, or a robot below it in the order,
        reported a choice from them. A robot that goes silent after that is most likely on its way to a
        far goal whose relays are not in place yet; re-planning the robots below would strand it."""
        order, rev = self.plan.order, self.plan.frontiers.revision
        if robot not in order:
            return True
        return any((rev, r) in self.chosen for r in order[order.index(robot):])

    def _blacklisted(self, x: float, y: float) -> bool:
        """explore_lite's remedy for unreachable goals: a spot robots failed to reach twice is dropped."""
        def near(goals):
            return sum(1 for gx, gy in goals if (gx - x) ** 2 + (gy - y) ** 2 < self.BLACKLIST_M ** 2)
        return near(self.tried) >= self.BLACKLIST_TRIES or near(self.visited) >= self.BLACKLIST_VISITS

    def _count_goal(self, c: Completion, cells, merged) -> None:
        """A completed goal counts as a visit (and a failure, if it failed) toward dropping its spot, and
        a view's cells still unknown on ``merged`` count one view in vain (central/tree_policy.py).
        Reached or not: a view that failed leads where its robot cannot drive (its own map blocks the
        way), and planning it again would only fail again."""
        if c.kind in GOAL_KINDS:
            self.visited.append(tuple(c.goal))
            if c.status == "failed":
                self.tried.append(tuple(c.goal))
        if merged is not None and c.kind == VIEW and cells:
            self.tree.viewed(merged[0], merged[1], cells)

    def _stalled(self) -> str | None:
        """STALL_END when the relay tree's views have stopped paying (STALL_ITERATIONS) a second time,
        STALL_ITERATIONS or more iterations after the first, when excursions began to go first; else None."""
        k = STALL_ITERATIONS
        floor = STALL_CELLS_PER_ITERATION * self.m.min_frontier_cells * k
        last = len(self.known_cells) - 1
        if last < k or self.known_cells[-1] - self.known_cells[-1 - k] >= floor:
            return None
        if self.stalled_at is None:
            self.stalled_at = last
            log.info("the last %d iterations revealed %d cells, fewer than %d: excursions go first now", k,
                     self.known_cells[-1] - self.known_cells[-1 - k], floor)
            return None
        if last - self.stalled_at < k:
            return None
        log.info("the last %d iterations revealed %d cells, fewer than %d, excursions first", k,
                 self.known_cells[-1] - self.known_cells[-1 - k], floor)
        return STALL_END

    def _settle_views(self, t: float, grid, meta) -> None:
        """Count the views that completed beyond reach, now that their completion and the map sent with
        it are in; a view whose completion has not come ``iteration_timeout_s`` after its iteration
        ended (its robot lost, or its frames) counts on the map as it is. Without this, an excursion
        that ended without its completion was planned again and again (office, 1 robot at 2 m: the
        same view twice in a row, to the sim-time cap)."""
        merged = (grid, meta)
        late, self.late = self.late, []
        for c in late:
            key = _goal_key(c.goal)
            if key not in self.pending_views:
                continue
            if self.maps.get(c.robot, (None, None, -1))[2] < c.map_version:
                self.late.append(c)  # its map is still on its way
                continue
            self._count_goal(c, self.pending_views.pop(key)[1], merged)
        for key, (ended_t, cells) in list(self.pending_views.items()):
            if t - ended_t > self.m.iteration_timeout_s:
                del self.pending_views[key]
                self.tree.viewed(grid, meta, cells)

    def _end_iteration(self, t: float, out: TickOutput) -> None:
        merged = self._merged()
        if merged is not None:
            self.known_cells.append(int(np.count_nonzero(merged[0] != UNKNOWN)))
        for c in self.completions.values():
            self._count_goal(c, self.expected.pop(_goal_key(c.goal), None), merged)
        for key, cells in self.expected.items():
            self.pending_views[key] = (t, cells)  # its robot is away: counted once its completion is in
        self.expected = {}
        out.publish.append((keys.EVAL_MAP, self._eval_map(t, final=False)))
        kinds = {r: c.kind for r, c in self.completions.items()}
        out.publish.append((keys.EVAL_ITERATION, encode(EvalIteration(self.iteration, t, -1, kinds))))
        log.info("iteration %d done at sim %.1f s: %s", self.iteration, t, kinds)
        self.idle = bool(self.last_order) and all(kinds.get(r) in IDLE_KINDS for r in self.last_order)
        if self.idle:
            # Algorithm 7's last case for the whole team ends the run. With robots missing from the
            # hierarchy (out of reach, or lost), it ends once they have been lost for missing_wait_s
            # (they may be stalled, or rebooting), or after it has happened end_streak times in a row
            if len(self.transforms) == len(self.m.robots):  # unplaced robots may still join: no count
                self.all_start_streak += 1
            missing = set(self.m.robots) - set(self.last_order)
            gone = all(t - self.presence.lost_at.get(r, t) >= self.m.missing_wait_s for r in missing)
            # the relay tree sends robots beyond reach: a missing robot that is lost is most likely on its
            # way back with its map, so only missing_wait_s ends the run while one is (the streak ended
            # runs with a robot's maps still out: house 4 robots at 2 m, seed 1, lost 134 maps)
            away = self.m.policy == "tree" and any(r in self.presence.lost for r in missing)
            if gone or (self.all_start_streak >= self.m.end_streak and not away):
                return self._end(t, out, REACH_END if self.m.policy == "tree" else "every robot defaulted to its start")
        else:
            self.all_start_streak = 0
        self._to("gather", t)

    def _end(self, t: float, out: TickOutput, reason: str) -> None:
        self.ended = reason
        self._changed = True
        log.info("run ends at sim %.1f s after %d iterations: %s", t, self.iteration, reason)
        if self.merged is None:
            self._merged()
        reach = self._reach_at_end()
        out.publish += self._final_map(t)
        out.publish.append((keys.CONTROL_END, encode(End(reason, self.iteration, t, *reach))))
        if reach[0] > 0:
            log.warning("run ends with %d unknown cells within the team's reach (%d unobservable)", *reach)

    def _reach_at_end(self) -> tuple[int, int]:
        """What a lidar could still see from places the team's chain reaches (central/tree_policy.py), on
        the final merged map: (unknown cells, cells found unobservable). The relay tree ends only when this
        is below a robot's worth; the thesis policy may end with more (docs/algorithms.md, "No early end")."""
        if self.merged is None:
            return (-1, -1)
        grid, meta = self.merged
        team = [r for r in sorted(self.m.robots) if r in self.transforms]
        if not team:
            return (-1, -1)
        reach = self.tree.plan(grid, meta, [self._robot_xy(r, self.t) for r in team], self._blacklisted).reach
        return (reach.cells, reach.unobservable)

    def on_shutdown(self) -> list:
        """The world ended the run (its sim-time cap, or a stop): what to publish before leaving. The
        final merged map, from every map received so far, as when central ends the run itself; without
        it a capped run would be judged on the map of its last finished iteration."""
        if self.ended is not None:
            return []  # _end published it already
        self.ended = "ended by the world"
        self._merged()
        return self._final_map(self.t)

    def _final_map(self, t: float) -> list:
        """The final merged map for the evaluator, and OUT/map.yaml (map_server format)."""
        if self.merged is None:
            return []
        if self.out_dir is not None:
            from mapcore.mapio import save_map
            self.out_dir.mkdir(parents=True, exist_ok=True)
            save_map(self.out_dir / "map.yaml", self.merged[0], self.merged[1])
        return [(keys.EVAL_MAP, self._eval_map(t, final=True))]

