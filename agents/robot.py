"""One robot's logic, stepped once per sim tick: mapping, map upload, hierarchy, navigation, relaying.

It sees only its own odometry and lidar and the radio frames delivered to it; it never reads ground truth.
Its map and pose estimate are in its own frame (start pose = origin); central's common-frame points are
converted with the transform central sends in every frontier list.
"""
from __future__ import annotations

import logging
import math

import numpy as np

from agents import deadlines
from agents.mapping import LogOddsGrid
from agents.matefix import MateFixParams, carried_forward, carried_var, fit_disc, fix_tracked
from agents.local_explore import pick_local_goal
from agents.phantom_filter import drop_phantoms, erase_seen_side
from agents.modes import START, Act, Decision, Mode, Modes, Tick
from agents.navigator import Navigator
from agents.slam import PoseTracker, SlamConfig, compose, relative
from agents.yielding import Mate, in_the_way, refuge, upcoming
from mapcore.post_kinds import VIEW
from protocol import keys
from protocol.codec import RejectLog, deflate_cells, encode
from protocol.codec import FrameError, decode
from protocol.hierarchy import choose_from, handed_on
from protocol.messages import (BeaconInfo, ChoiceReport, Completion, EvalEstimate, EvalTeamEvent, FrontierList,
                               Home, MapUpdate, PassDown, Placement, RobotConfig)
from protocol.node import TickInput, TickOutput
from protocol.presence import Presence
from protocol.routing import Router

log = logging.getLogger("agents")
CENTRAL = 0


def to_frame(T, x, y):
    """Common-frame point to the frame whose pose in the common frame is T."""
    tx, ty, th = T
    dx, dy = x - tx, y - ty
    c, s = math.cos(th), math.sin(th)
    return (c * dx + s * dy, -s * dx + c * dy)


def from_frame(T, x, y):
    tx, ty, th = T
    c, s = math.cos(th), math.sin(th)
    return (tx + c * x - s * y, ty + s * x + c * y)


class Robot:
    MAP_PERIOD_S = 2.0
    SAVE_EVERY_S = 2.0  # sim seconds between saves of its state (protocol/snapshot.py)
    TEAMMATE_MASK_M = 0.45  # lidar hits this close to a teammate's beaconed position are the teammate
    TEAMMATE_FRESH_S = 1.5
    MATE_FIX = MateFixParams()

    def __init__(self, cfg: RobotConfig):
        self.id = cfg.robot
        self.cfg = cfg
        self.rejects = RejectLog(f"robot {self.id}")
        self.router = Router(self.id)
        self.grid = LogOddsGrid()
        # SLAM as every robot runs it (SlamConfig's defaults), with what the scenario sets
        self.tracker = PoseTracker(self.grid, SlamConfig(range_max=cfg.lidar_range_max, mate_fix=bool(cfg.teammate_fixes)))
        self.odom_at_estimate = None  # odometry reading at the tracker's last update
        self.phantom_discs = 0  # robot-sized discs left out of the map by shape (agents/phantom_filter.py)
        self._phantom_log_t = 0.0
        self._mate_tracks: dict = {}  # teammate id -> agents.matefix.MateTrack (teammate fixes)
        self._beacons: dict = {}  # teammate id -> (beacon payload, frame, its Mate): each decoded once
        # fixes from teammates in view (agents/matefix.py), as the scenario's slam.teammate_fixes says
        self.teammate_fixes = self.tracker.config.mate_fix
        self.last_cmd = (0.0, 0.0)
        self.nav = Navigator(cfg)
        self.pose = (0.0, 0.0, 0.0)
        self.map_version = 0
        self.map_dirty = False
        self.next_map_t = 0.0
        self.iteration = 0
        self.plan = (0, 0)  # (iteration, revision) of the hierarchy lists it last chose from
        self.inbox: dict[tuple[int, int], dict[str, object]] = {}
        self.goal_iteration = None
        self.goal_kind = ""
        self.goal_common = (0.0, 0.0)
        self.transform = None
        self.last_choice = None
        self.modes = Modes()  # what it drives to around and between goals (agents/modes.py)
        self.going_home = False  # central passed on the operator's "go home": no more hierarchy goals
        # teammates and central it has heard, and which of them have gone silent (for the evaluator; the
        # routing re-chains around a lost relay by itself, and central re-plans the hierarchy)
        self.presence = Presence(self.id, (CENTRAL,), cfg.lost_after_s)
        self.t = 0.0
        self.next_save_t = 0.0

    # ------------------------------------------------------------------ tick

    @property
    def node_id(self) -> int:
        return self.id

    def snapshot_due(self) -> bool:
        """Whether the state after this tick is to be saved (every SAVE_EVERY_S)."""
        if self.t + 1e-9 < self.next_save_t:
            return False
        self.next_save_t = self.t + self.SAVE_EVERY_S
        return True

    def resumed(self) -> None:
        """This robot was restored from its saved state by a restarted process."""
        self.router.after_restart()
        self.presence.restart()

    def step(self, inp: TickInput) -> TickOutput:
        t = inp.t
        self.t = t
        out = TickOutput()
        for f in inp.frames:
            for d in self.router.receive(f, t):
                self._on_payload(d, t)
        for e in self.presence.update(self.router.heard, t):
            out.publish.append((keys.eval_team(self.id), encode(EvalTeamEvent(self.id, t, e.about, e.event, ""))))
        odom = tuple(inp.odom) if inp.odom is not None else None
        if odom is not None and self.odom_at_estimate is not None:
            # between scans: the last SLAM estimate moved on by odometry
            self.pose = compose(self.tracker.pose, relative(self.odom_at_estimate, odom))
        elif odom is not None:
            self.pose = odom
        self._set_beacon(t)
        if inp.scan is not None:
            self.nav.on_scan(inp.scan)
            # map from 1 s on, when teammates' beacons are in (masking them needs our transform, which
            # with known start poses arrives well before; with feature merging it follows the map)
            if odom is not None and t >= deadlines.MAP_AFTER_S:
                changes = self.tracker.map_changes
                heard = self.teammates(t)
                self._forget_unheard_mates(heard)
                mates = self._in_view(heard)
                ends = self._beam_ends(inp.scan) if mates else None  # for the fixes and the mask alike
                seen = self._mates_seen(inp.scan, ends, mates, t) if self.teammate_fixes and mates else []
                # teammates heard are masked at their beacons; any seen but not heard by their shape
                scan, phantoms = drop_phantoms(self._mask_teammates(inp.scan, ends, mates), self.pose,
                                               self.cfg.radius, self.grid.logodds, self.grid.meta)
                self.phantom_discs += len(phantoms)
                if phantoms and t >= self._phantom_log_t:
                    self._phantom_log_t = t + 10.0
                    log.info("robot %d: %d robot-sized discs in view left out of the map so far", self.id,
                             self.phantom_discs)
                for _, centre in phantoms:  # and what a scan that missed one drew of it is taken back
                    self.map_dirty |= erase_seen_side(self.grid.logodds, self.grid.meta, self.pose, centre,
                                                      self.cfg.radius) > 0
                self.pose = self.tracker.update(odom, scan)
                if seen:
                    self.pose = self._fix_from_mates(seen, t)
                self.odom_at_estimate = odom
                self.grid.clear_disc(self.pose[0], self.pose[1], self.cfg.radius)
                self.map_dirty = self.map_dirty or self.tracker.map_changes != changes
            out.publish.append((keys.eval_estimate(self.id), encode(EvalEstimate(self.id, inp.tick, self.pose))))
        self._maybe_choose(t)
        out.cmd = self._drive(t)
        self.last_cmd = out.cmd
        if self.map_dirty and t >= self.next_map_t:
            self._send_map(t)
        out.frames = self.router.poll(t)
        return out

    def stats(self) -> dict:
        st = dict(self.router.stats)
        st.update(self.router.delivery_stats())
        st["map_version"] = self.map_version
        st["phantom_discs"] = self.phantom_discs
        for k, v in self.tracker.stats.items():
            if isinstance(v, (int, float)):
                st[f"slam_{k}"] = v
        return st

    def _set_beacon(self, t: float) -> None:
        """Tell the others, in every beacon, where this robot is and where it is about to drive."""
        if self.transform is None:
            return
        moving = self.nav.goal is not None
        path = []
        if moving and self.nav.path:
            for x, y in upcoming(self.nav.path, self.pose):
                path += list(from_frame(self.transform, x, y))
        x, y = from_frame(self.transform, self.pose[0], self.pose[1])
        # the direction of travel, so that a listener can carry the position forward (reversing: turned)
        heading = self.pose[2] + self.transform[2] + (math.pi if self.last_cmd[0] < 0 else 0.0)
        info = BeaconInfo(x, y, moving, path[:64], abs(self.last_cmd[0]), self.tracker.unconstrained_m, t,
                          math.atan2(math.sin(heading), math.cos(heading)))
        self.router.beacon_payload = encode(info)
        # the team beyond the neighbours gets it without the path: yielding needs a path only from a
        # teammate close enough to be in the way, which is within radio range (docs/architecture.md)
        info.path = []
        self.router.beacon_brief = encode(info)

    def teammates(self, t: float) -> list[Mate]:
        """Teammates in this robot's frame, from their beacons (no ground truth)."""
        if self.transform is None:
            return []
        out = []
        for origin, (payload, heard) in sorted(self.router.heard.items()):
            if origin in (self.id, CENTRAL) or t - heard > self.TEAMMATE_FRESH_S or not payload:
                continue
            T = self.transform
            cached = self._beacons.get(origin)
            if cached is not None and cached[0] == payload and cached[1] == T:
                out.append(cached[2])  # the same beacon in the same frame: the same teammate
                continue
            try:
                info = decode(payload, BeaconInfo)
            except FrameError as e:
                self.rejects.reject(f"beacon from {origin}", e.reason)
                continue
            path = [to_frame(T, info.path[i], info.path[i + 1]) for i in range(0, len(info.path) - 1, 2)]
            mate = Mate(origin, *to_frame(T, info.x, info.y), info.moving, path, info.speed, info.drift_m,
                        info.t, info.heading - T[2])
            self._beacons[origin] = (payload, T, mate)
            out.append(mate)
        return out

    # a teammate's beaconed position may lag by a second or so of driving (its beacon's age, hop by hop)
    IN_VIEW_MARGIN_M = 1.0

    def _in_view(self, mates: list[Mate]) -> list[Mate]:
        """The teammates this scan can see at all: within lidar range, give or take their beacon's lag.
        The others cannot be in it, and checking each scan against the whole team grew with its size."""
        reach = self.cfg.lidar_range_max + self.TEAMMATE_MASK_M + self.IN_VIEW_MARGIN_M
        x, y = self.pose[0], self.pose[1]
        return [m for m in mates if math.hypot(m.x - x, m.y - y) < reach]

    def _mates_seen(self, scan: np.ndarray, ends, mates: list[Mate], t: float):
        """``mates`` whose disc this scan sees: (mate, disc centre in the body frame) for each one whose hits
        fit a disc of our radius (agents/matefix.py). A moving teammate's beaconed position is carried
        forward to ``t``.
        ``ends``: ``_beam_ends(scan)``."""
        out = []
        hit, ex, ey = ends
        if not hit.any():
            return out
        ang = np.arange(len(scan)) * (2 * math.pi / len(scan))
        r = np.where(hit, scan, 0.0)
        bx, by = r * np.cos(ang), r * np.sin(ang)  # body frame
        p = self.MATE_FIX
        for m in mates:
            if m.speed > p.still_speed:
                m = carried_forward(m, t)
            on = hit & (np.hypot(ex - m.x, ey - m.y) < self.TEAMMATE_MASK_M)
            if int(on.sum()) < p.min_hits:
                continue
            fit = fit_disc(np.column_stack([bx[on], by[on]]), self.cfg.radius)
            if fit is not None and fit[1] <= p.max_fit_rms_m:
                out.append((m, fit[0]))
        return out

    def _fix_from_mates(self, seen, t: float):
        """The tracker's estimate after fixes from the teammates seen, along its weak direction."""
        tr = self.tracker
        p = self.MATE_FIX
        for m, centre in seen:
            pose, gain, self._mate_tracks[m.id] = fix_tracked(
                self._mate_tracks.get(m.id), tr.pose, tr.weak_direction, tr.unconstrained_m, (m.x, m.y), centre,
                m.drift_m, p, carried_var(m, t, p))
            if pose is not None:
                tr.fix_along_weak(pose, gain)
        return tr.pose

    def _forget_unheard_mates(self, mates) -> None:
        """What we knew of a teammate's error is void once it is no longer heard. (A teammate that moved
        keeps its track: ``fix_tracked`` widens it by the distance moved.)"""
        heard = {m.id for m in mates}
        for i in [i for i in self._mate_tracks if i not in heard]:
            del self._mate_tracks[i]

    def _beam_ends(self, scan: np.ndarray):
        """Which beams hit something, and where they end in this robot's frame at its current estimate."""
        x, y, th = self.pose
        ang = th + np.arange(len(scan)) * (2 * math.pi / len(scan))
        hit = np.isfinite(scan)
        return hit, x + np.where(hit, scan, 0) * np.cos(ang), y + np.where(hit, scan, 0) * np.sin(ang)

    def _mask_teammates(self, scan: np.ndarray, ends, mates: list[Mate]) -> np.ndarray:
        """Drop beams that end on one of ``mates``, so robots do not map each other as walls. ``ends``:
        ``_beam_ends(scan)``."""
        if not mates:
            return scan
        hit, ex, ey = ends
        mask = np.zeros(len(scan), bool)
        for m in mates:
            mask |= hit & (np.hypot(ex - m.x, ey - m.y) < self.TEAMMATE_MASK_M)
        if not mask.any():
            return scan
        scan = scan.copy()
        scan[mask] = np.nan
        return scan

    def _drive(self, t: float):
        """What to drive to this tick: the hierarchy goal, a refuge out of a teammate's way, back to the
        post after yielding, back toward the start when cut off from central, or a frontier of its own map
        while unplaced. agents/modes.py decides from this tick's facts; this gathers them, finds a refuge or
        a local frontier when asked, steps the navigator, and completes the goal. Returns (v, w)."""
        x, y = self.pose[0], self.pose[1]
        linked = self.router.next_hop(CENTRAL, t) is not None
        mates = self.teammates(t)
        if self.modes.has_goal:
            # on the way to a goal, give way only to a higher-ranked robot that is close
            movers = [m for m in mates if m.moving and m.id < self.id and math.hypot(m.x - x, m.y - y) < 1.0]
        else:
            movers = [m for m in mates if m.moving]
        facts = Tick(t, (x, y), linked, in_the_way(self.pose, movers), self.transform is not None)
        was = self.modes.mode
        decision = self.modes.before_nav(
            facts, lambda: refuge(self.grid.to_grid(), self.grid.meta, self.pose, mates, self.cfg.radius),
            lambda anchor: pick_local_goal(self.grid.to_grid(), self.grid.meta, self.pose, anchor, self.cfg.radius))
        if decision.mode is Mode.REGROUP and was is not Mode.REGROUP:
            log.info("robot %d has had no route to central for %.0f s: driving back toward its start", self.id,
                     self.modes.unlinked_for(t))
        self._apply(decision, t)
        if decision.act is not Act.NAVIGATE:
            return (0.0, 0.0)
        v, w, status = self.nav.step(self.pose, self.grid, t)
        decision = self.modes.after_nav(status, t, (x, y))
        self._apply(decision, t)
        return (v, w) if decision.act is Act.DRIVE else (0.0, 0.0)

    def _apply(self, decision: Decision, t: float) -> None:
        """Carry out a mode decision: the navigator's new drive, and the goal's completion."""
        why = self.nav.failure or "the goal's deadline passed"  # read before a retarget clears it
        if decision.retarget:
            if decision.goal is None:
                self.nav.clear()
            else:
                self.nav.set_goal(decision.goal, t)
        if decision.act in (Act.ARRIVED, Act.FAILED):
            self._complete(decision.act.value, t, why if decision.act is Act.FAILED else "")

    # ------------------------------------------------------------------ radio payloads

    def _on_payload(self, d, t) -> None:
        key = f"radio/rx/{self.id} from {d.origin}"
        if d.ptype in ("frontiers", "passdown"):
            msg = self.rejects.decode(key, d.payload, FrontierList if d.ptype == "frontiers" else PassDown)
            if msg is not None and not self.going_home and (msg.iteration, msg.revision) > self.plan:
                self.inbox.setdefault((msg.iteration, msg.revision), {})[d.ptype] = msg
        elif d.ptype == "home":
            msg = self.rejects.decode(key, d.payload, Home)
            if msg is None:
                return
            if d.origin != CENTRAL:
                self.rejects.reject(key, "home from a node other than central")
            elif not self.going_home:
                self._go_home(t)
        elif d.ptype == "placement":
            msg = self.rejects.decode(key, d.payload, Placement)
            if msg is not None and self.id in msg.transforms:
                self.transform = msg.transforms[self.id]  # the newest placement wins (it may be refined)
        else:
            self.rejects.reject(key, f"unexpected payload type {d.ptype!r}")

    def _go_home(self, t: float) -> None:
        """The operator's "go home", from central: drop the hierarchy goal and whatever lists wait, drive
        to the start pose (this robot's own frame origin), and report back with a completion of kind
        "home" (arrived, or failed at the goal's deadline)."""
        self.going_home = True
        self.inbox = {}
        self.goal_iteration = self.iteration
        self.goal_kind = "home"
        self.goal_common = from_frame(self.transform, *START) if self.transform is not None else START
        d = math.hypot(START[0] - self.pose[0], START[1] - self.pose[1])
        self.modes.assign(START, deadlines.goal_deadline(t, d, self.cfg))
        self.nav.set_goal(START, t)
        log.info("robot %d: sent home by the operator, %.1f m from its start", self.id, d)

    def _maybe_choose(self, t) -> None:
        """Algorithm 6 on the newest complete (FrontierList, PassDown) pair: choose, hand the rest down to
        the next robot of the order, drive to the choice. A re-plan of the iteration (a higher revision,
        central/replan.py) replaces the goal of an earlier revision."""
        ready = [plan for plan, m in self.inbox.items() if "frontiers" in m and "passdown" in m]
        if not ready or self.going_home:
            return
        plan = max(ready)
        fl: FrontierList = self.inbox[plan]["frontiers"]
        pd: PassDown = self.inbox[plan]["passdown"]
        self.inbox = {k: v for k, v in self.inbox.items() if k > plan}
        if self.id not in fl.order or self.id not in fl.transforms:
            self.rejects.reject("frontiers", "robot not in the hierarchy order")
            return
        it = fl.iteration
        self.plan = plan
        self.iteration = it
        self.transform = fl.transforms[self.id]
        choice = choose_from(fl, pd, self.id)
        self.last_choice = choice
        log.info("robot %d iteration %d%s: %s goal (%.2f, %.2f), %d relays passed down", self.id, it,
                 f" (re-plan {fl.revision})" if fl.revision else "", choice.kind, choice.pose[0], choice.pose[1],
                 len(choice.passdown))
        idx = fl.order.index(self.id)
        if idx + 1 < len(fl.order):
            nxt = fl.order[idx + 1]
            fl2, pd2 = handed_on(fl, choice)
            self.router.send(nxt, "frontiers", encode(fl2))
            self.router.send(nxt, "passdown", encode(pd2))
        self.router.send(CENTRAL, "choice", encode(ChoiceReport(it, fl.revision, self.id, choice.kind)))
        self.goal_iteration = it
        self.goal_kind = choice.kind
        self.goal_common = tuple(choice.pose)
        goal = to_frame(self.transform, *choice.pose)
        d = math.hypot(goal[0] - self.pose[0], goal[1] - self.pose[1])
        self.modes.assign(goal, deadlines.goal_deadline(t, d, self.cfg), view=choice.kind == VIEW)
        self.nav.set_goal(goal, t)

    def _complete(self, status: str, t: float, why: str = "") -> None:
        """Tell central the goal completed (``status``: arrived | failed, ``why`` it failed), with the map
        as it is now."""
        self._send_map(t)
        msg = Completion(self.goal_iteration, self.id, status, self.goal_kind, self.map_version, self.goal_common)
        self.router.send(CENTRAL, "completion", encode(msg))
        log.info("robot %d iteration %d: %s (%s)%s", self.id, self.goal_iteration, status, self.goal_kind,
                 f": {why}" if why else "")
        self.goal_iteration = None

    def _send_map(self, t: float) -> None:
        grid, meta = self.grid.crop_known(margin=1)
        if grid.size == 0:
            return
        self.map_version += 1
        msg = MapUpdate(self.id, self.map_version, t, grid.shape[0], grid.shape[1], meta.resolution,
                        (meta.origin_x, meta.origin_y), deflate_cells(grid))
        self.router.send(CENTRAL, "map", encode(msg), key="map")
        self.map_dirty = False
        self.next_map_t = t + self.MAP_PERIOD_S
