"""The world's lockstep engine: what the tick loop decides, with no transport and no wall clock.

Tick k goes out as the engine's ``inputs()`` (each live robot's sensors, each live node's radio batch,
the clock); the engine then waits for every live node's TxBatch(k) and every live robot's Cmd(k), fed in
through ``receive`` (raw bytes on a key, as they arrive) or ``handle`` (already decoded). ``advance()``
delivers tick k's frames as the radio input of tick k+1, applies the commands, steps physics and says
whether the run is over (central's End, the sim-time cap, or central gone).

The Zenoh world (world/server.py) and the in-process runner (relaymap/inprocess.py) both drive this one
engine, so a run's figures do not depend on which of them carried the messages. Wall-clock concerns
(how long a silent node is waited for, real-time pacing) stay with the caller: it asks ``waiting()``
and may ``drop`` a node.
"""
from __future__ import annotations

import logging
from pathlib import Path

from protocol import keys
from protocol.codec import encode
from protocol.messages import (Cmd, End, EvalEstimate, EvalIteration, EvalMap, EvalPlacement, EvalStats, EvalTeamEvent, EvalTruth,
                               RxBatch, Sensors, Shutdown, Tick, TxBatch, Working)
from world.recorder import Recorder
from world.sim import CENTRAL, World

log = logging.getLogger("world")

TRUTH_EVERY_TICKS = 10

# the keys the world reads: (key, or prefix ending in "/"), kind, expected message type
ROUTES = (
    (keys.radio_tx(0).rsplit("/", 1)[0] + "/", "tx", TxBatch),
    (keys.cmd(0).rsplit("/", 1)[0] + "/", "cmd", Cmd),
    (keys.working(0).rsplit("/", 1)[0] + "/", "working", Working),
    (keys.CONTROL_END, "end", End),
    (keys.EVAL_MAP, "map", EvalMap),
    (keys.EVAL_ITERATION, "iteration", EvalIteration),
    (keys.EVAL_PLACEMENT, "placement", EvalPlacement),
    (keys.eval_stats(0).rsplit("/", 1)[0] + "/", "stats", EvalStats),
    (keys.eval_estimate(0).rsplit("/", 1)[0] + "/", "estimate", EvalEstimate),
    (keys.eval_team(0).rsplit("/", 1)[0] + "/", "team", EvalTeamEvent),
)


class Lockstep:
    """One run's lockstep state: who is up and in the lockstep, what tick k has received, how it ends.

    It trusts no message: a node's TxBatch and Cmd count only for the tick it is waiting for, once each;
    anything else is rejected and counted. With ``accept_late`` (real-time pacing, where the world does
    not wait) a reply to an earlier tick is taken too, and its frames go out with the next delivery.
    """

    def __init__(self, world: World, recorder: Recorder, accept_late: bool = False, feed=None):
        self.world = world
        self.rec = recorder
        self.feed = feed  # the recording's and live view's feed (world/run_feed.py), or None
        self.accept_late = accept_late
        self.expected = {CENTRAL, *world.robots}
        self.alive: set[int] = set()  # liveliness token seen
        self.live: set[int] = set()  # in the lockstep and on the radio
        self.tx: dict[int, dict[int, list]] = {}  # tick -> node -> parsed transmissions
        self.cmds: dict[int, tuple[float, float]] = {}
        self.cmd_tick: dict[int, int] = {}
        self.end: End | None = None
        self.rx_next: dict[int, list[bytes]] = {}
        self.over: str | None = None  # why the run is over, once it is
        self.held_out: set[int] = set()  # nodes down by a fault and due back (world/faults.py)
        self.central_gone_at: float | None = None  # sim time central left the lockstep

    # ---------------------------------------------------------------- incoming messages

    def decode(self, key: str, payload: bytes) -> tuple[str, str, object] | None:
        """(kind, key, message) for what arrived on ``key``, or None: malformed messages are counted in
        the world's rejects, keys the world does not read (other nodes' inputs) are ignored. Touches no
        run state, so the Zenoh world calls it on its callback thread."""
        for prefix, kind, expected in ROUTES:
            if key == prefix or (prefix.endswith("/") and key.startswith(prefix)):
                msg = self.world.rejects.decode(key, payload, expected)
                return None if msg is None else (kind, key, msg)
        return None

    def receive(self, key: str, payload: bytes) -> None:
        """Decode and handle what arrived on ``key``."""
        decoded = self.decode(key, payload)
        if decoded is not None:
            self.handle(*decoded)

    def _this_tick(self, tick: int) -> bool:
        k = self.world.tick
        return tick == k or (self.accept_late and tick < k)

    def handle(self, kind: str, key: str, msg) -> int | None:
        """Act on one decoded message; ``kind`` "alive" carries True (token put) or False (token gone).
        Returns the node whose reply to the current tick this was (a TxBatch or a Cmd), or that says it
        is still computing that reply (Working), else None: only that resets the node's liveness timer."""
        node = keys.node_from_key(key)
        if kind == "alive":
            if node is None:
                return
            if msg:
                self.alive.add(node)
                if node in self.expected and self.world.tick > 0 and node not in self.live:
                    log.info("node %d joined at tick %d", node, self.world.tick)
                    self.live.add(node)
                    self.rec.faults.on_up(node, self.world.t)
            else:
                self.alive.discard(node)
                if node in self.live and self.over is None:
                    log.warning("node %d left (liveliness lost) at sim %.1f s", node, self.world.t)
                    self.live.discard(node)
                    self.rec.faults.on_down(node, self.world.t, "its liveliness token vanished")
        elif kind == "tx":
            if node not in self.expected:
                self.world.rejects.reject(key, "transmit key of an unknown node")
            elif not self._this_tick(msg.tick):
                self.world.rejects.reject(key, "transmit batch for another tick")
            elif node in self.tx.get(msg.tick, {}):
                self.world.rejects.reject(key, "second transmit batch for a tick")
            else:
                self.tx.setdefault(msg.tick, {})[node] = self.world.parse_tx(node, msg.frames)
                return node
        elif kind == "working":
            if node in self.expected and msg.tick == self.world.tick:
                return node
        elif kind == "cmd":
            if node not in self.world.robots:
                self.world.rejects.reject(key, "command for an unknown robot")
            elif not self._this_tick(msg.tick):
                self.world.rejects.reject(key, "command for another tick")
            elif msg.tick <= self.cmd_tick.get(node, -1):
                self.world.rejects.reject(key, "second command for a tick")
            else:
                self.cmds[node] = (msg.v, msg.w)
                self.cmd_tick[node] = msg.tick
                return node
        elif kind == "end":
            if self.end is None:
                self.end = msg
                self.rec.end_reason = msg.reason
                self.rec.end_reach = {"within_reach_cells": msg.within_reach, "unobservable_cells": msg.unobservable}
        elif kind == "map":
            self.rec.on_map(msg)
            if self.feed is not None:
                self.feed.on_merged_map(msg)
        elif kind == "iteration":
            self.rec.on_iteration(msg)
            if self.feed is not None:
                self.feed.on_iteration(msg)
        elif kind == "placement":
            self.rec.on_placement(msg)
        elif kind == "estimate":
            if node is not None and node == msg.robot:
                self.rec.on_estimate(msg)
                if self.feed is not None:
                    self.feed.on_estimate(msg)
        elif kind == "stats":
            if node is not None and node == msg.node:
                self.rec.on_stats(msg)
        elif kind == "team":
            if node is not None and node == msg.node:
                self.rec.on_team_event(msg)

    # ---------------------------------------------------------------- the tick

    def all_up(self) -> bool:
        """Every expected node has come up."""
        return self.expected <= self.alive

    def start(self) -> None:
        """Tick 0 may go out: every expected node is in the lockstep."""
        self.live = set(self.expected)

    def inputs(self) -> list[tuple[str, bytes]]:
        """The current tick's inputs as (key, bytes): each live robot's sensors, each live node's radio
        batch, then the clock."""
        w = self.world
        k = w.tick
        self.rec.on_sense(k)
        out = []
        for rid in sorted(w.robots):
            if rid in self.live:
                odom, scan = w.sense(rid)
                if self.feed is not None and scan is not None:
                    self.feed.on_scan(rid, scan)
                out.append((keys.sensors(rid), encode(Sensors(k, w.t, odom, None if scan is None else scan.tobytes()))))
        for n in sorted(self.live):
            out.append((keys.radio_rx(n), encode(RxBatch(k, self.rx_next.get(n, [])))))
        out.append((keys.CLOCK, encode(Tick(k, w.t))))
        if self.feed is not None:
            self.feed.on_tick(self.live)
        return out

    def waiting(self) -> set[int]:
        """The live nodes the current tick still waits for: no TxBatch yet, or (robots) no Cmd yet."""
        k = self.world.tick
        got = self.tx.get(k, {})
        return {n for n in self.live if n not in got or (n in self.world.robots and self.cmd_tick.get(n, -1) < k)}

    def fault_down(self, node: int, spec: str) -> None:
        """Take ``node`` out of the lockstep at this tick: a fault (world/faults.py) has just stopped it."""
        if node in self.live:
            self.live.discard(node)
            self.rec.faults.on_down(node, self.world.t, f"fault {spec}")

    def drop(self, node: int) -> None:
        """Take ``node`` out of the lockstep and the radio (it stopped answering)."""
        if node in self.live:
            self.live.discard(node)
            self.rec.faults.on_down(node, self.world.t, "it stopped answering")

    def advance(self) -> list[tuple[str, bytes]]:
        """Close the current tick: deliver its frames, apply the commands, step physics, and decide whether
        the run is over (``over``). Returns what goes out besides the next tick's inputs (the true poses
        every TRUTH_EVERY_TICKS ticks)."""
        w = self.world
        k = w.tick
        replies = self.tx.pop(k, {})
        for old in [t for t in self.tx if t < k]:
            late = self.tx.pop(old)  # late answers (real-time mode): send them now
            for n, frames in late.items():
                replies.setdefault(n, []).extend(frames)
        on_air = {n: f for n, f in replies.items() if n in self.live}
        if self.feed is not None:
            self.feed.on_air(on_air)
        self.rx_next = w.deliver(on_air, self.live)
        w.step({r: self.cmds.get(r, (0.0, 0.0)) for r in w.robots if r in self.live})
        self.rec.on_tick()
        out = []
        if w.tick % TRUTH_EVERY_TICKS == 0:
            out.append((keys.EVAL_TRUTH, encode(EvalTruth(w.tick, w.t, {i: r.pose for i, r in w.robots.items()}))))
        limits = w.scenario.limits
        if self.end is not None:
            self.over = f"central ended the run: {self.end.reason}"
        elif w.t >= limits.max_sim_time_s:
            self.rec.end_reason = f"sim time cap {limits.max_sim_time_s:.0f} s"
            self.over = self.rec.end_reason
        elif self._central_gone_for_good():
            self.rec.end_reason = "central is gone"
            self.over = f"central has been gone for {limits.central_grace_s:g} s; ending the run"
        return out

    def _central_gone_for_good(self) -> bool:
        """Central out of the lockstep for longer than the scenario's grace (sim time), and not due back
        from a fault: while it is away the robots finish their goals and hold their maps."""
        if CENTRAL in self.live or CENTRAL in self.held_out:
            self.central_gone_at = None
            return False
        if self.central_gone_at is None:
            self.central_gone_at = self.world.t
        return self.world.t - self.central_gone_at >= self.world.scenario.limits.central_grace_s

    # ---------------------------------------------------------------- the end

    def shutdown(self) -> tuple[str, bytes]:
        """The message that tells every node the run is over (they answer with their final output and stats)."""
        return keys.CONTROL_SHUTDOWN, encode(Shutdown(self.rec.end_reason or "ended"))

    def stats_missing(self) -> set[int]:
        """Nodes still up whose final stats have not come in."""
        return (self.expected & self.alive) - set(self.rec.stats)

    def result(self, out_dir: Path | None, wall_s: float) -> dict:
        """The evaluation; with ``out_dir``, also written there (result.json, final.png with the last links)."""
        if out_dir is None:
            return self.rec.result(wall_s)
        pos = self.world.positions(self.live)
        links = [(pos[a], pos[b]) for a, b in self.world.medium.links(pos)]
        return self.rec.write(out_dir, wall_s, links)
