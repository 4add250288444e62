"""The lockstep node shell shared by central and every robot.

A node's logic is a *handler*: a plain object with ``step(TickInput) -> TickOutput``, ``stats()`` and a
``rejects`` RejectLog. It never sees Zenoh, so it can be tested on its own. ``LockstepNode`` does the
Zenoh part: it collects the world's inputs for each tick (clock, radio batch, and for robots the
sensors), calls the handler once the tick is complete, then publishes the motor command and the radio
batch (which also tells the world the node is done with the tick). Turning the world's messages into a
``TickInput`` and a ``TickOutput`` into the messages sent are plain functions (``tick_input``,
``tick_replies``), which the in-process runner calls too.

Zenoh callbacks only decode and enqueue; all work happens on the node's own loop (REFERENCE.md:
never block in, or call Zenoh from, a callback).
"""
from __future__ import annotations

import logging
import queue
import threading
import time
from dataclasses import dataclass, field

import numpy as np
import zenoh

from protocol import keys, snapshot
from protocol.codec import FrameError, RejectLog, decode, encode
from protocol.messages import (MAX_FRAME_BYTES, Cmd, EvalStats, Frame, Home, Paused, RxBatch, Sensors, Shutdown,
                               Starting, Tick, TxBatch, Working)
from protocol.patience import DEFAULT_SILENCE_S, EXIT_GAVE_UP, Patience

log = logging.getLogger("protocol.node")

# incomplete ticks a node holds: the world sends one tick at a time, so more than a few are stale (the
# clock ticks a dropped node hears without their radio batches)
MAX_PENDING_TICKS = 64
WORKING_EVERY_S = 2.0  # wall seconds: well inside the world's liveness (20 s by default)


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
    def __init__(self, session: zenoh.Session, node_id: int, handler, robot: bool,
                 idle_timeout_s: float = DEFAULT_SILENCE_S, state_path=None, patience: Patience | None = None):
        self.session = session
        self.state_path = state_path  # where the handler is saved when it asks (protocol/snapshot.py)
        self.id = node_id
        self.handler = handler
        self.robot = robot
        # renewed by every input and by the world's start-up status (protocol/patience.py)
        self.patience = patience if patience is not None else Patience(idle_timeout_s)
        self.rejects: RejectLog = handler.rejects
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._pending: dict[int, _Pending] = {}
        self._last_tick = -1
        self.shutdown_reason: str | None = None
        self._busy_tick: int | None = None  # the tick whose step is running (for _say_working)
        self._busy_since = 0.0

    # callbacks: decode and enqueue only
    def _on(self, kind: str, expected):
        def cb(sample):
            key = str(sample.key_expr)
            msg = self.rejects.decode(key, sample.payload, expected)  # sized before it is copied
            if msg is not None:
                self._q.put((kind, msg))
        return cb

    def run(self) -> str:
        s = self.session
        subs = [
            s.declare_subscriber(keys.CLOCK, self._on("tick", Tick)),
            s.declare_subscriber(keys.radio_rx(self.id), self._on("rx", RxBatch)),
            s.declare_subscriber(keys.CONTROL_SHUTDOWN, self._on("shutdown", Shutdown)),
            s.declare_subscriber(keys.CONTROL_PAUSED, self._on("paused", Paused)),
            s.declare_subscriber(keys.CONTROL_STARTING, self._on("starting", Starting)),
        ]
        if hasattr(self.handler, "on_home"):  # central: the operator's "go home", from the world
            subs.append(s.declare_subscriber(keys.CONTROL_HOME, self._on("home", Home)))
        if self.robot:
            subs.append(s.declare_subscriber(keys.sensors(self.id), self._on("sensors", Sensors)))
        self._tx = s.declare_publisher(keys.radio_tx(self.id), congestion_control=zenoh.CongestionControl.BLOCK)
        self._cmd = s.declare_publisher(keys.cmd(self.id), congestion_control=zenoh.CongestionControl.BLOCK)
        self._await_route([self._tx, self._cmd] if self.robot else [self._tx])
        token = s.liveliness().declare_token(keys.alive(self.id))
        log.info("node %d up, waiting for the world's clock", self.id)
        stop = threading.Event()
        threading.Thread(target=self._say_working, args=(stop,), daemon=True).start()
        try:
            self._loop()
        finally:
            stop.set()
            if self.shutdown_reason not in (None, "world silent"):
                self._publish_final()
            self._publish_stats()
            token.undeclare()
            for sub in subs:
                sub.undeclare()
        return self.shutdown_reason or "unknown"

    def _say_working(self, stop: threading.Event) -> None:
        """While one tick's step has run for WORKING_EVERY_S wall seconds, say so every WORKING_EVERY_S:
        the world then waits for the reply instead of dropping this node as silent. Only wall time is
        involved: the reply, and so the run, is the same however long the step takes."""
        while not stop.wait(WORKING_EVERY_S):
            tick = self._busy_tick
            if tick is not None and time.monotonic() - self._busy_since >= WORKING_EVERY_S:
                try:
                    self.session.put(keys.working(self.id), encode(Working(tick)))
                except Exception as e:  # the session is closing
                    log.debug("node %d could not say it is working: %s", self.id, e)

    def _await_route(self, publishers, timeout_s: float = 10.0) -> None:
        """Wait until the router has told each publisher of the world's subscriber: a publisher sends only
        where it knows of one, so a reply put before then would be lost and the lockstep would wait for
        it. Only then does the node announce itself (its liveliness token). Wall clock, start-up only."""
        deadline = time.monotonic() + timeout_s
        while not all(p.matching_status.matching for p in publishers) and time.monotonic() < deadline:
            time.sleep(0.02)

    def _loop(self) -> None:
        patience = self.patience
        patience.heard()
        while self.shutdown_reason is None:
            try:
                kind, msg = self._q.get(timeout=1.0)
            except queue.Empty:
                # wall-clock only guards against a vanished world; it never shapes a decision
                if patience.exhausted():
                    log.error("node %d gives up: %s", self.id, patience.reason())
                    self.shutdown_reason = "world silent"
                continue
            if kind == "starting":  # the world is preparing, or waiting for the others: no tick yet
                patience.heard(f"{msg.phase}: {msg.detail}")
                continue
            patience.heard()
            if kind == "shutdown":
                self.shutdown_reason = msg.reason
                break
            if kind == "paused":  # the world holds the clock: it is there, and no tick is due
                continue
            if kind == "home":
                # the world sends it between ticks, before the inputs of the tick it takes effect in
                self.handler.on_home(msg)
                continue
            reason = self._unexpected(kind, msg)
            if reason is not None:
                self.rejects.reject(self._input_key(kind), reason)
                continue
            p = self._pending.setdefault(msg.tick, _Pending())
            setattr(p, kind, msg)
            if p.tick is not None and p.rx is not None and (p.sensors is not None or not self.robot):
                self._process(p)

    def _unexpected(self, kind: str, msg) -> str | None:
        """Why an input for ``msg.tick`` is not the one this node expects, or None: only ticks after the
        last one processed count (a node that stalled resumes at whatever tick the world is at), once
        each; at most MAX_PENDING_TICKS incomplete ticks are held, the oldest dropped first."""
        if msg.tick <= self._last_tick:
            return f"{kind} for a tick already processed"
        p = self._pending.get(msg.tick)
        if p is not None and getattr(p, kind) is not None:
            return f"second {kind} for a tick"
        if p is None and len(self._pending) >= MAX_PENDING_TICKS:
            # the oldest incomplete tick gives way: a node the world dropped hears the clock without its
            # radio batch, and must still take the tick it is let back in at
            del self._pending[min(self._pending)]
        return None

    def _input_key(self, kind: str) -> str:
        return {"tick": keys.CLOCK, "rx": keys.radio_rx(self.id), "sensors": keys.sensors(self.id)}[kind]

    def _process(self, p: _Pending) -> None:
        k = p.tick.tick
        for old in [t for t in self._pending if t <= k]:
            del self._pending[old]
        self._last_tick = k
        inp = tick_input(self.id, self.rejects, p.tick, p.rx, p.sensors if self.robot else None)
        own = {keys.cmd(self.id): self._cmd, keys.radio_tx(self.id): self._tx}
        self._busy_since, self._busy_tick = time.monotonic(), k
        try:
            out = self.handler.step(inp)
        finally:
            self._busy_tick = None
        if self.state_path is not None and self.handler.snapshot_due():
            snapshot.save(self.state_path, self.handler)  # before the replies: what they acknowledge is kept
        for key, data in tick_replies(self.id, k, out, self.robot):
            if key in own:
                own[key].put(data)
            else:
                self.session.put(key, data, congestion_control=zenoh.CongestionControl.BLOCK)

    def _publish_final(self) -> None:
        """What the handler has to say once the world has ended the run (central: its final merged map),
        published before the stats, which the world waits for."""
        try:
            for key, data in final_output(self.handler):
                self.session.put(key, data, congestion_control=zenoh.CongestionControl.BLOCK)
        except Exception as e:  # the world may be gone already
            log.warning("node %d could not publish its final output: %s", self.id, e)

    def _publish_stats(self) -> None:
        key, data = stats_message(self.id, self.handler)
        try:
            self.session.put(key, data)
        except Exception as e:  # the world may be gone already
            log.warning("node %d could not publish its stats: %s", self.id, e)


# ---------------------------------------------------------------- the node's side of a tick, transport-free
# LockstepNode and the in-process runner (relaymap/inprocess.py) both go through these, so a handler sees
# and sends exactly what goes over the wire.

def tick_input(node_id: int, rejects: RejectLog, tick: Tick, rx: RxBatch, sensors: Sensors | None) -> TickInput:
    """The handler's input for one tick from the world's messages: the radio frames that decode (the
    others are counted in ``rejects``), and for robots the odometry and the scan as float32 ranges."""
    frames = []
    for raw in rx.frames:
        f = rejects.decode(keys.radio_rx(node_id), raw, Frame)
        if f is not None:
            frames.append(f)
    inp = TickInput(tick.tick, tick.t, frames)
    if sensors is not None:
        inp.odom = sensors.odom
        if sensors.scan is not None:
            inp.scan = np.frombuffer(sensors.scan, dtype=np.float32)
    return inp


def tick_replies(node_id: int, tick: int, out: TickOutput, robot: bool) -> list[tuple[str, bytes]]:
    """What a node sends for tick ``tick``, as (key, bytes) in sending order: the handler's eval/control
    publications, the robot's motor command, then the radio batch, which tells the world the node is done
    with the tick. Frames over MAX_FRAME_BYTES are dropped (and logged), never sent."""
    replies = list(out.publish)
    if robot:
        v, w = out.cmd if out.cmd is not None else (0.0, 0.0)
        replies.append((keys.cmd(node_id), encode(Cmd(tick, float(v), float(w)))))
    raws = []
    for f in out.frames:
        raw = encode(f)
        if len(raw) > MAX_FRAME_BYTES:
            log.warning("node %d dropped an outgoing %s frame of %d bytes (limit %d)", node_id, f.ptype,
                        len(raw), MAX_FRAME_BYTES)
            continue
        raws.append(raw)
    replies.append((keys.radio_tx(node_id), encode(TxBatch(tick, raws))))
    return replies


def final_output(handler) -> list[tuple[str, bytes]]:
    """What the handler publishes once the world has ended the run (its ``on_shutdown``, if it has one)."""
    final = getattr(handler, "on_shutdown", None)
    return [] if final is None else list(final())


def stats_message(node_id: int, handler) -> tuple[str, bytes]:
    """The node's final counters for the evaluator: its rejected frames by reason and the handler's stats."""
    st = handler.stats()
    return keys.eval_stats(node_id), encode(EvalStats(
        node_id, dict(handler.rejects.by_reason), int(st.get("max_hops", 0)), int(st.get("delivered", 0)),
        {k: float(v) for k, v in st.items() if k not in ("max_hops", "delivered")}))


def fetch_patiently(session: zenoh.Session, key: str, patience: Patience, ask_s: float = 2.0) -> bytes:
    """Query ``key`` until a reply arrives, for as long as the world keeps up its start-up status
    (``patience`` is renewed by each); TimeoutError once it has been silent for ``patience.silence_s``."""
    def on_status(sample):
        try:
            msg = decode(sample.payload.to_bytes(), Starting)
        except FrameError:
            return
        patience.heard(f"{msg.phase}: {msg.detail}")

    sub = session.declare_subscriber(keys.CONTROL_STARTING, on_status)
    try:
        while True:
            for reply in session.get(key, timeout=ask_s):
                if reply.ok is not None:
                    return reply.ok.payload.to_bytes()
            if patience.exhausted():
                raise TimeoutError(patience.reason())
            time.sleep(0.2)
    finally:
        sub.undeclare()


def serve(prog: str, connect: str, node_id: int, config_type, make_handler, robot: bool,
          config_timeout_s: float, credentials=None, tls=None, state_path=None, resume: bool = False,
          handler_type=None, zenoh_file: dict | None = None) -> int:
    """The whole life of a lockstep node process: connect, fetch this node's configuration from the
    world, run the handler until shutdown, close. Returns the process exit code. With ``state_path`` the
    handler is saved there as it asks; with ``resume`` it is loaded from there instead of made anew (a
    restarted process goes on where the crashed one was; the configuration is still fetched, as a check
    that the world knows this node). ``zenoh_file`` is the --zenoh-config file's settings."""
    import signal
    import sys

    from protocol.session import open_client

    signal.signal(signal.SIGTERM, lambda *_: (_ for _ in ()).throw(KeyboardInterrupt()))
    handler = None
    if resume:
        try:
            handler = snapshot.load(state_path, handler_type, node_id)
        except snapshot.SnapshotError as e:
            print(f"{prog}: error: --resume: {e}", file=sys.stderr)
            return 1
        handler.resumed()
        log.info("node %d resumes from %s", node_id, state_path)
    try:
        session = open_client(connect, credentials=credentials, tls=tls, zenoh_file=zenoh_file)
    except ConnectionError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 1
    log.info("node %d joined the router at %s", node_id, connect or "the --zenoh-config file's endpoints")
    patience = Patience(config_timeout_s)
    try:
        try:
            cfg = decode(fetch_patiently(session, keys.config(node_id), patience), config_type)
        except TimeoutError as e:
            print(f"{prog}: error: gave up waiting for the configuration of node {node_id}: {e}", file=sys.stderr)
            return EXIT_GAVE_UP
        except FrameError as e:
            print(f"{prog}: error: no valid configuration for node {node_id}: {e}", file=sys.stderr)
            return 1
        if handler is None:
            handler = make_handler(cfg)
        node = LockstepNode(session, node_id, handler, robot=robot, state_path=state_path, patience=patience)
        reason = node.run()
        log.info("node %d exits: %s", node_id, reason)
        if reason == "world silent":
            print(f"{prog}: error: node {node_id} gave up: {patience.reason()}", file=sys.stderr)
            return EXIT_GAVE_UP
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        session.close()
