"""One robot's logic, stepped once per sim tick: mapping, map upload, hierarchy, navigation, relaying.

It sees only its own odometry and lidar and the radio frames delivered to it; it never reads ground truth.
Its map and pose estimate are in its own frame (start pose = origin); central's common-frame points are
converted with the transform central sends in every frontier list.
"""
from __future__ import annotations

import logging
import math
import zlib

import numpy as np

from agents.choice import FrontierPoint, backup, choose  # noqa: F401  (backup is used inside choose)
from agents.mapping import LogOddsGrid
from agents.navigator import Navigator
from protocol import keys
from protocol.codec import RejectLog, encode
from protocol.codec import FrameError, decode
from protocol.messages import (BeaconInfo, Completion, EvalEstimate, FrontierList, MapUpdate, PassDown,
                               RobotConfig)
from protocol.node import TickInput, TickOutput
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


def decode_points(points) -> list[FrontierPoint]:
    out = []
    for p in points:
        if len(p) < 4 or len(p) % 2:
            continue
        path = [(p[i], p[i + 1]) for i in range(4, len(p), 2)]
        out.append(FrontierPoint(p[0], p[1], int(p[2]), None if p[3] < 0 else p[3], path))
    return out


def encode_points(points: list[FrontierPoint]) -> list[list[float]]:
    out = []
    for fp in points:
        row = [fp.x, fp.y, float(fp.size), -1.0 if fp.geo_dist is None else fp.geo_dist]
        for x, y in fp.path:
            row += [x, y]
        out.append(row)
    return out


class Robot:
    MAP_PERIOD_S = 2.0
    TEAMMATE_MASK_M = 0.45  # lidar hits this close to a teammate's beaconed position are the teammate
    TEAMMATE_FRESH_S = 1.5
    STRANDED_S = 15.0  # idle this long without a route to central: drive back toward the start

    def __init__(self, cfg: RobotConfig):
        self.id = cfg.robot
        self.cfg = cfg
        self.rejects = RejectLog(f"robot {self.id}")
        self.router = Router(self.id)
        self.grid = LogOddsGrid()
        self.nav = Navigator(cfg)
        self.pose = (0.0, 0.0, 0.0)
        self.map_version = 0
        self.map_dirty = False
        self.next_map_t = 0.0
        self.iteration = 0
        self.inbox: dict[int, dict[str, object]] = {}
        self.goal_iteration = None
        self.goal_kind = ""
        self.goal_common = (0.0, 0.0)
        self.transform = None
        self.last_choice = None
        self.no_route_since = None
        self.regrouping = False

    # ------------------------------------------------------------------ tick

    def step(self, inp: TickInput) -> TickOutput:
        t = inp.t
        out = TickOutput()
        for f in inp.frames:
            for d in self.router.receive(f, t):
                self._on_payload(d, t)
        if inp.odom is not None:
            self.pose = tuple(inp.odom)  # this issue: the estimate is integrated odometry
        if self.transform is not None:
            self.router.beacon_payload = encode(BeaconInfo(*from_frame(self.transform, self.pose[0], self.pose[1])))
        if inp.scan is not None:
            scan = self._mask_teammates(inp.scan, t)
            self.grid.update(self.pose, scan, range_max=self.cfg.lidar_range_max)
            self.map_dirty = True
            self.nav.on_scan(inp.scan)
            out.publish.append((keys.eval_estimate(self.id), encode(EvalEstimate(self.id, inp.tick, self.pose))))
        self._maybe_choose(t)
        if self.goal_iteration is not None:
            v, w, status = self.nav.step(self.pose, self.grid, t)
            out.cmd = (v, w)
            if status in ("arrived", "failed"):
                self._complete(status, t)
        else:
            out.cmd = self._regroup(t)
        if self.map_dirty and t >= self.next_map_t:
            self._send_map(t)
        out.frames = self.router.poll(t)
        return out

    def stats(self) -> dict:
        st = dict(self.router.stats)
        st["map_version"] = self.map_version
        return st

    def teammates(self, t: float) -> list[tuple[float, float]]:
        """Teammates' positions in this robot's frame, from their beacons (no ground truth)."""
        if self.transform is None:
            return []
        out = []
        for origin, (payload, heard) in sorted(self.router.heard.items()):
            if origin in (self.id, CENTRAL) or t - heard > self.TEAMMATE_FRESH_S or not payload:
                continue
            try:
                info = decode(payload, BeaconInfo)
            except FrameError as e:
                self.rejects.reject(f"beacon from {origin}", e.reason)
                continue
            out.append(to_frame(self.transform, info.x, info.y))
        return out

    def _mask_teammates(self, scan: np.ndarray, t: float) -> np.ndarray:
        """Drop beams that end on a teammate, so robots do not map each other as walls."""
        mates = self.teammates(t)
        if not mates:
            return scan
        x, y, th = self.pose
        ang = th + np.arange(len(scan)) * (2 * math.pi / len(scan))
        hit = np.isfinite(scan)
        ex = x + np.where(hit, scan, 0) * np.cos(ang)
        ey = y + np.where(hit, scan, 0) * np.sin(ang)
        mask = np.zeros(len(scan), bool)
        for mx, my in mates:
            mask |= hit & (np.hypot(ex - mx, ey - my) < self.TEAMMATE_MASK_M)
        if not mask.any():
            return scan
        scan = scan.copy()
        scan[mask] = np.nan
        return scan

    def _regroup(self, t: float):
        """Idle with no route to central for a while: head back toward the start, where central is."""
        if self.router.next_hop(CENTRAL, t) is not None:
            self.no_route_since = None
            if self.regrouping:
                self.regrouping = False
                self.nav.clear()
            return (0.0, 0.0)
        if self.no_route_since is None:
            self.no_route_since = t
        if not self.regrouping and t - self.no_route_since > self.STRANDED_S:
            log.info("robot %d has had no route to central for %.0f s: driving back toward its start", self.id,
                     t - self.no_route_since)
            self.regrouping = True
            self.nav.set_goal((0.0, 0.0), t)
        if self.regrouping:
            v, w, status = self.nav.step(self.pose, self.grid, t)
            if status in ("arrived", "failed"):
                self.nav.clear()
            return (v, w)
        return (0.0, 0.0)

    # ------------------------------------------------------------------ radio payloads

    def _on_payload(self, d, t) -> None:
        key = f"radio/rx/{self.id} from {d.origin}"
        if d.ptype == "frontiers":
            msg = self.rejects.decode(key, d.payload, FrontierList)
            if msg is not None and msg.iteration > self.iteration:
                self.inbox.setdefault(msg.iteration, {})["frontiers"] = msg
        elif d.ptype == "passdown":
            msg = self.rejects.decode(key, d.payload, PassDown)
            if msg is not None and msg.iteration > self.iteration:
                self.inbox.setdefault(msg.iteration, {})["passdown"] = msg
        else:
            self.rejects.reject(key, f"unexpected payload type {d.ptype!r}")

    def _maybe_choose(self, t) -> None:
        ready = [it for it, m in self.inbox.items() if "frontiers" in m and "passdown" in m]
        if not ready:
            return
        it = max(ready)
        fl: FrontierList = self.inbox[it]["frontiers"]
        pd: PassDown = self.inbox[it]["passdown"]
        self.inbox = {k: v for k, v in self.inbox.items() if k > it}
        if self.id not in fl.order or self.id not in fl.transforms:
            self.rejects.reject("frontiers", "robot not in the hierarchy order")
            return
        self.iteration = it
        self.transform = fl.transforms[self.id]
        idx = fl.order.index(self.id)
        below = len(fl.order) - idx - 1
        start_common = (self.transform[0], self.transform[1])
        choice = choose(decode_points(fl.points), [tuple(p) for p in pd.poses], tuple(fl.source), fl.range_m,
                        below, start_common, w_r=fl.w_r, w_n=fl.w_n)
        self.last_choice = choice
        log.info("robot %d iteration %d: %s goal (%.2f, %.2f), %d relays passed down", self.id, it, choice.kind,
                 choice.pose[0], choice.pose[1], len(choice.passdown))
        if below > 0:
            nxt = fl.order[idx + 1]
            fl2 = FrontierList(it, fl.order, fl.source, fl.range_m, encode_points(choice.frontiers), fl.transforms,
                               fl.w_r, fl.w_n)
            self.router.send(nxt, "frontiers", encode(fl2))
            self.router.send(nxt, "passdown", encode(PassDown(it, [tuple(p) for p in choice.passdown])))
        self.regrouping = False
        self.goal_iteration = it
        self.goal_kind = choice.kind
        self.goal_common = tuple(choice.pose)
        gx, gy = to_frame(self.transform, *choice.pose)
        self.nav.set_goal((gx, gy), t)

    def _complete(self, status: str, t: float) -> None:
        self._send_map(t)
        msg = Completion(self.goal_iteration, self.id, status, self.goal_kind, self.map_version, self.goal_common)
        self.router.send(CENTRAL, "completion", encode(msg))
        log.info("robot %d iteration %d: %s (%s)", self.id, self.goal_iteration, status, self.goal_kind)
        self.goal_iteration = None
        self.nav.clear()

    def _send_map(self, t: float) -> None:
        grid, meta = self.grid.crop_known(margin=1)
        if grid.size == 0:
            return
        self.map_version += 1
        msg = MapUpdate(self.id, self.map_version, t, grid.shape[0], grid.shape[1], meta.resolution,
                        (meta.origin_x, meta.origin_y), zlib.compress(np.ascontiguousarray(grid, np.int8).tobytes(), 6))
        self.router.send(CENTRAL, "map", encode(msg), key="map")
        self.map_dirty = False
        self.next_map_t = t + self.MAP_PERIOD_S
