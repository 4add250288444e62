"""The lockstep node shell shared by central and every robot.

A node's logic is a *handler*: a plain object with ``step(TickInput) -> TickOutput``, ``stats()`` and a
``rejects`` RejectLog. It never sees Zenoh, so it can be tested on its own. ``LockstepNode`` does the
Zenoh part: it collects the world's inputs for each tick (clock, radio batch, and for robots the
sensors), calls the handler once the tick is complete, then publishes the motor command and the radio
batch (which also tells the world the node is done with the tick).

Zenoh callbacks only decode and enqueue; all work happens on the node's own loop (REFERENCE.md:
never block in, or call Zenoh from, a callback).
"""
from __future__ import annotations

import logging
import queue
import time
from dataclasses import dataclass, field

import numpy as np
import zenoh

from protocol import keys
from protocol.codec import RejectLog, encode
from protocol.messages import (MAX_FRAME_BYTES, Cmd, EvalStats, Frame, RxBatch, Sensors, Shutdown, Tick,
                               TxBatch)

log = logging.getLogger("protocol.node")


@dataclass
class TickInput:
    tick: int
    t: float
    frames: list  # decoded, valid Frames delivered by the radio this tick
    odom: tuple | None = None  # robots only: odometry pose in the robot frame
    scan: np.ndarray | None = None  # robots only, every lidar period: float32 ranges


@dataclass
class TickOutput:
    frames: list = field(default_factory=list)  # Frames to transmit
    cmd: tuple[float, float] | None = None  # robots: (v, w)
    publish: list = field(default_factory=list)  # (key, bytes) on the eval/control plane


class _Pending:
    __slots__ = ("tick", "rx", "sensors")

    def __init__(self):
        self.tick = self.rx = self.sensors = None


class LockstepNode:
    def __init__(self, session: zenoh.Session, node_id: int, handler, robot: bool, idle_timeout_s: float = 120.0):
        self.session = session
        self.id = node_id
        self.handler = handler
        self.robot = robot
        self.idle_timeout_s = idle_timeout_s
        self.rejects: RejectLog = handler.rejects
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._pending: dict[int, _Pending] = {}
        self._last_tick = -1
        self.shutdown_reason: str | None = None

    # callbacks: decode and enqueue only
    def _on(self, kind: str, expected):
        def cb(sample):
            key = str(sample.key_expr)
            msg = self.rejects.decode(key, sample.payload.to_bytes(), expected)
            if msg is not None:
                self._q.put((kind, msg))
        return cb

    def run(self) -> str:
        s = self.session
        subs = [
            s.declare_subscriber(keys.CLOCK, self._on("tick", Tick)),
            s.declare_subscriber(keys.radio_rx(self.id), self._on("rx", RxBatch)),
            s.declare_subscriber(keys.CONTROL_SHUTDOWN, self._on("shutdown", Shutdown)),
        ]
        if self.robot:
            subs.append(s.declare_subscriber(keys.sensors(self.id), self._on("sensors", Sensors)))
        self._tx = s.declare_publisher(keys.radio_tx(self.id), congestion_control=zenoh.CongestionControl.BLOCK)
        self._cmd = s.declare_publisher(keys.cmd(self.id), congestion_control=zenoh.CongestionControl.BLOCK)
        token = s.liveliness().declare_token(keys.alive(self.id))
        log.info("node %d up, waiting for the world's clock", self.id)
        try:
            self._loop()
        finally:
            if self.shutdown_reason not in (None, "world silent"):
                self._publish_final()
            self._publish_stats()
            token.undeclare()
            for sub in subs:
                sub.undeclare()
        return self.shutdown_reason or "unknown"

    def _loop(self) -> None:
        last_input = time.monotonic()
        while self.shutdown_reason is None:
            try:
                kind, msg = self._q.get(timeout=1.0)
            except queue.Empty:
                # wall-clock only guards against a vanished world; it never shapes a decision
                if time.monotonic() - last_input > self.idle_timeout_s:
                    self.shutdown_reason = "world silent"
                continue
            last_input = time.monotonic()
            if kind == "shutdown":
                self.shutdown_reason = msg.reason
                break
            if msg.tick <= self._last_tick:
                continue
            p = self._pending.setdefault(msg.tick, _Pending())
            setattr(p, kind, msg)
            if p.tick is not None and p.rx is not None and (p.sensors is not None or not self.robot):
                self._process(p)

    def _process(self, p: _Pending) -> None:
        k = p.tick.tick
        for old in [t for t in self._pending if t <= k]:
            del self._pending[old]
        self._last_tick = k
        frames = []
        for raw in p.rx.frames:
            f = self.rejects.decode(keys.radio_rx(self.id), raw, Frame)
            if f is not None:
                frames.append(f)
        inp = TickInput(k, p.tick.t, frames)
        if self.robot:
            inp.odom = p.sensors.odom
            if p.sensors.scan is not None:
                inp.scan = np.frombuffer(p.sensors.scan, dtype=np.float32)
        out: TickOutput = self.handler.step(inp)
        for key, data in out.publish:
            self.session.put(key, data, congestion_control=zenoh.CongestionControl.BLOCK)
        if self.robot:
            v, w = out.cmd if out.cmd is not None else (0.0, 0.0)
            self._cmd.put(encode(Cmd(k, float(v), float(w))))
        raws = []
        for f in out.frames:
            raw = encode(f)
            if len(raw) > MAX_FRAME_BYTES:
                log.warning("node %d dropped an outgoing %s frame of %d bytes (limit %d)", self.id, f.ptype,
                            len(raw), MAX_FRAME_BYTES)
                continue
            raws.append(raw)
        self._tx.put(encode(TxBatch(k, raws)))

    def _publish_final(self) -> None:
        """What the handler has to say once the world has ended the run (central: its final merged map),
        published before the stats, which the world waits for."""
        final = getattr(self.handler, "on_shutdown", None)
        if final is None:
            return
        try:
            for key, data in final():
                self.session.put(key, data, congestion_control=zenoh.CongestionControl.BLOCK)
        except Exception as e:  # the world may be gone already
            log.warning("node %d could not publish its final output: %s", self.id, e)

    def _publish_stats(self) -> None:
        st = self.handler.stats()
        try:
            self.session.put(keys.eval_stats(self.id), encode(EvalStats(
                self.id, dict(self.rejects.by_reason), int(st.get("max_hops", 0)), int(st.get("delivered", 0)),
                {k: float(v) for k, v in st.items() if k not in ("max_hops", "delivered")})))
        except Exception as e:  # the world may be gone already
            log.warning("node %d could not publish its stats: %s", self.id, e)


def serve(prog: str, connect: str, node_id: int, config_type, make_handler, robot: bool,
          config_timeout_s: float) -> int:
    """The whole life of a lockstep node process: connect, fetch this node's configuration from the
    world, run the handler until shutdown, close. Returns the process exit code."""
    import signal
    import sys

    from protocol.codec import FrameError, decode
    from protocol.session import fetch, open_client

    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    try:
        session = open_client(connect)
    except ConnectionError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 1
    try:
        try:
            cfg = decode(fetch(session, keys.config(node_id), config_timeout_s), config_type)
        except (TimeoutError, FrameError) as e:
            print(f"{prog}: error: no valid configuration for node {node_id}: {e}", file=sys.stderr)
            return 1
        reason = LockstepNode(session, node_id, make_handler(cfg), robot=robot).run()
        log.info("node %d exits: %s", node_id, reason)
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        session.close()
