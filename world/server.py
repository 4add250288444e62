"""The world's Zenoh loop: hosts the router, owns the clock, and moves sensor data and radio frames.

Lockstep (default): tick k+1 starts only when every live node has answered tick k (its TxBatch, and for
robots its Cmd). A node silent for ``liveness_s`` wall seconds, or whose liveliness token vanishes, is
dropped from the lockstep and from the radio, so a dead node never stalls the world. With a target
real-time factor instead, the world ticks on the wall clock and uses whatever answers have arrived.
"""
from __future__ import annotations

import logging
import queue
import time
from pathlib import Path

import zenoh

from protocol import keys
from protocol.codec import encode
from protocol.messages import (Cmd, End, EvalEstimate, EvalIteration, EvalMap, EvalPlacement, EvalStats, EvalTruth, RxBatch,
                               Sensors, Shutdown, Tick, TxBatch)
from world.recorder import Recorder
from world.sim import CENTRAL, World

log = logging.getLogger("world")


class WorldServer:
    def __init__(self, session: zenoh.Session, world: World, recorder: Recorder, *, out_dir: Path | None,
                 liveness_s: float = 20.0, startup_s: float = 120.0, rtf: float | None = None,
                 progress_every_s: float = 10.0, print_fn=print):
        self.s = session
        self.world = world
        self.rec = recorder
        self.out_dir = out_dir
        self.liveness_s = liveness_s
        self.startup_s = startup_s
        self.rtf = rtf
        self.progress_every_s = progress_every_s
        self.print = print_fn
        self.q: queue.SimpleQueue = queue.SimpleQueue()
        self.expected = {CENTRAL, *world.robots}
        self.alive: set[int] = set()
        self.live: set[int] = set()  # in lockstep
        self.tx: dict[int, dict[int, list]] = {}  # tick -> node -> transmissions
        self.cmds: dict[int, tuple[float, float]] = {}
        self.cmd_tick: dict[int, int] = {}
        self.end: End | None = None
        self.rx_next: dict[int, list[bytes]] = {}

    # ---------------------------------------------------------------- callbacks (enqueue only)

    # one subscriber for everything the world reads: a single callback thread keeps each sender's
    # messages in the order it sent them (separate subscribers each get their own thread, and then a
    # central's End could overtake its last TxBatch and make the run end a tick late)
    _ROUTES = (
        (keys.radio_tx(0).rsplit("/", 1)[0] + "/", "tx", (TxBatch,)),
        (keys.cmd(0).rsplit("/", 1)[0] + "/", "cmd", (Cmd,)),
        (keys.CONTROL_END, "end", (End,)),
        (keys.EVAL_MAP, "map", (EvalMap,)),
        (keys.EVAL_ITERATION, "iteration", (EvalIteration,)),
        (keys.EVAL_PLACEMENT, "placement", (EvalPlacement,)),
        (keys.eval_stats(0).rsplit("/", 1)[0] + "/", "stats", (EvalStats,)),
        (keys.eval_estimate(0).rsplit("/", 1)[0] + "/", "estimate", (EvalEstimate,)),
    )

    def _on_sample(self, sample) -> None:
        k = str(sample.key_expr)
        for prefix, kind, expected in self._ROUTES:
            if k == prefix or (prefix.endswith("/") and k.startswith(prefix)):
                msg = self.world.rejects.decode(k, sample.payload.to_bytes(), *expected)
                if msg is not None:
                    self.q.put((kind, k, msg))
                return
        # anything else under the prefix is other nodes' input, not the world's

    def _on_alive(self, sample) -> None:
        self.q.put(("alive", str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT))

    def run(self) -> dict | None:
        s = self.s
        subs = [
            s.declare_subscriber(keys.PREFIX + "/**", self._on_sample),
            s.liveliness().declare_subscriber(keys.ALIVE_ALL, self._on_alive, history=True),
        ]

        def pub(key):
            # remote only: the world's own subscriber must not hear its own clock and deliveries
            return s.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                       allowed_destination=zenoh.Locality.REMOTE)

        self.pub_truth = pub(keys.EVAL_TRUTH)
        self.pub_clock = pub(keys.CLOCK)
        self.pub_rx = {n: pub(keys.radio_rx(n)) for n in self.expected}
        self.pub_sensors = {n: pub(keys.sensors(n)) for n in self.world.robots}
        t_wall0 = time.monotonic()
        try:
            if not self._wait_for_nodes():
                return None
            t_wall0 = time.monotonic()
            self._ticks(t_wall0)
            return self._finish(time.monotonic() - t_wall0)
        finally:
            for sub in subs:
                sub.undeclare()

    # ---------------------------------------------------------------- phases

    def _drain(self, timeout: float) -> bool:
        """Handle one queued message (waiting up to ``timeout``); False if none came."""
        try:
            kind, key, msg = self.q.get(timeout=max(timeout, 0.0))
        except queue.Empty:
            return False
        node = keys.node_from_key(key)
        if kind == "alive":
            if node is None:
                return True
            if msg:
                self.alive.add(node)
                if node in self.expected and self.world.tick > 0 and node not in self.live:
                    log.info("node %d joined at tick %d", node, self.world.tick)
                    self.live.add(node)
            else:
                self.alive.discard(node)
                if node in self.live:
                    log.warning("node %d left (liveliness lost) at sim %.1f s", node, self.world.t)
                    self.live.discard(node)
        elif kind == "tx":
            if node not in self.expected:
                self.world.rejects.reject(key, "transmit key of an unknown node")
            else:
                self.tx.setdefault(msg.tick, {})[node] = self.world.parse_tx(node, msg.frames)
        elif kind == "cmd":
            if node not in self.world.robots:
                self.world.rejects.reject(key, "command for an unknown robot")
            elif msg.tick >= self.cmd_tick.get(node, -1):
                self.cmds[node] = (msg.v, msg.w)
                self.cmd_tick[node] = msg.tick
        elif kind == "end":
            if self.end is None:
                self.end = msg
                self.rec.end_reason = msg.reason
        elif kind == "map":
            self.rec.on_map(msg)
        elif kind == "iteration":
            self.rec.on_iteration(msg)
        elif kind == "placement":
            self.rec.on_placement(msg)
        elif kind == "estimate":
            if node is not None and node == msg.robot:
                self.rec.on_estimate(msg)
        elif kind == "stats":
            if node is not None and node == msg.node:
                self.rec.on_stats(msg)
        return True

    def _wait_for_nodes(self) -> bool:
        deadline = time.monotonic() + self.startup_s
        self.print(f"world: waiting for central and {len(self.world.robots)} robots "
                   f"(nodes {sorted(self.expected)})", flush=True)
        while not self.expected <= self.alive:
            if time.monotonic() > deadline:
                missing = sorted(self.expected - self.alive)
                self.print(f"world: nodes {missing} did not come up within {self.startup_s:.0f} s", flush=True)
                return False
            self._drain(0.2)
        self.live = set(self.expected)
        return True

    def _ticks(self, t_wall0: float) -> None:
        w = self.world
        limits = w.scenario.limits
        next_progress = self.progress_every_s
        while True:
            k = w.tick
            # inputs for tick k
            self.rec.on_sense(k)
            for rid in sorted(w.robots):
                if rid not in self.live:
                    continue
                odom, scan = w.sense(rid)
                self.pub_sensors[rid].put(encode(Sensors(k, w.t, odom, None if scan is None else scan.tobytes())))
            for n in sorted(self.live):
                self.pub_rx[n].put(encode(RxBatch(k, self.rx_next.get(n, []))))
            self.pub_clock.put(encode(Tick(k, w.t)))
            self._await_replies(k, t_wall0)
            # advance
            replies = self.tx.pop(k, {})
            for old in [t for t in self.tx if t < k]:
                late = self.tx.pop(old)  # late answers (real-time mode): send them now
                for n, frames in late.items():
                    replies.setdefault(n, []).extend(frames)
            self.rx_next = w.deliver({n: f for n, f in replies.items() if n in self.live}, self.live)
            w.step({r: self.cmds.get(r, (0.0, 0.0)) for r in w.robots if r in self.live})
            self.rec.on_tick()
            if w.tick % 10 == 0:
                self.pub_truth.put(encode(EvalTruth(w.tick, w.t, {i: r.pose for i, r in w.robots.items()})))
            if w.t >= next_progress:
                next_progress += self.progress_every_s
                wall = time.monotonic() - t_wall0
                self.print(f"progress: iteration {self.rec.iterations} | coverage {self.rec.coverage:5.1f} % | "
                           f"sim {w.t:7.1f} s | wall {wall:6.1f} s | rtf {w.t / max(wall, 1e-6):5.2f}x | "
                           f"live {sorted(self.live)}", flush=True)
            if self.end is not None:
                self.print(f"world: central ended the run: {self.end.reason}", flush=True)
                return
            if w.t >= limits.max_sim_time_s:
                self.rec.end_reason = f"sim time cap {limits.max_sim_time_s:.0f} s"
                self.print(f"world: {self.rec.end_reason}", flush=True)
                return
            if CENTRAL not in self.live:
                self.rec.end_reason = "central is gone"
                self.print("world: central is gone; ending the run", flush=True)
                return

    def _await_replies(self, k: int, t_wall0: float) -> None:
        w = self.world
        if self.rtf:
            deadline = t_wall0 + (w.t + w.dt) / self.rtf
            while time.monotonic() < deadline:
                self._drain(deadline - time.monotonic())
            return
        last_progress = time.monotonic()
        while True:
            got = self.tx.get(k, {})
            waiting = {n for n in self.live if n not in got or (n in w.robots and self.cmd_tick.get(n, -1) < k)}
            if not waiting:
                return
            if self._drain(0.5):
                last_progress = time.monotonic()
            elif time.monotonic() - last_progress > self.liveness_s:
                for n in sorted(waiting):
                    log.warning("node %d silent for %.0f s at tick %d: dropped from lockstep", n, self.liveness_s, k)
                    self.print(f"world: node {n} stopped answering; continuing without it", flush=True)
                    self.live.discard(n)

    def _finish(self, wall_s: float) -> dict:
        reason = self.rec.end_reason or "ended"
        self.s.put(keys.CONTROL_SHUTDOWN, encode(Shutdown(reason)), congestion_control=zenoh.CongestionControl.BLOCK,
                   allowed_destination=zenoh.Locality.REMOTE)
        # collect every node's final stats (and central's final map) before writing results
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and not set(self.expected & self.alive) <= set(self.rec.stats):
            self._drain(0.1)
        while self._drain(0.3):
            pass
        links = []
        pos = self.world.positions(self.live)
        for a, b in self.world.medium.links(pos):
            links.append((pos[a], pos[b]))
        if self.out_dir is None:
            return self.rec.result(wall_s)
        return self.rec.write(self.out_dir, wall_s, links)
