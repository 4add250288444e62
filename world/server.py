"""The world's Zenoh shell around the lockstep engine (world/lockstep.py): hosts the router's traffic,
puts the engine's outputs on their keys and feeds it what arrives.

Lockstep (default): tick k+1 starts only when every live node has answered tick k (its TxBatch, and for
robots its Cmd). A node silent for ``liveness_s`` wall seconds, or whose liveliness token vanishes, is
dropped from the lockstep and from the radio, so a dead node never stalls the world. With a target
real-time factor instead, the world ticks on the wall clock and uses whatever answers have arrived.
Both are wall-clock matters and live here; everything the tick decides lives in the engine.
"""
from __future__ import annotations

import logging
import queue
import sys
import threading
import time
from pathlib import Path

import zenoh

from protocol import keys
from protocol.codec import FrameError, decode, encode
from protocol.messages import Home, OperatorCommand, Paused
from world import faults as faultlib
from world.faults import FaultSchedule
from world.lockstep import Lockstep
from world.operator import OperatorConsole, RunView
from world.recorder import Recorder
from world.sim import World
from world.startup import NodeWait, StartupStatus

log = logging.getLogger("world")


class WorldServer:
    STEP_CAP_S = 900.0  # wall seconds one tick may take a node that keeps saying it is working

    def __init__(self, session: zenoh.Session, world: World, recorder: Recorder, *, out_dir: Path | None,
                 liveness_s: float = 20.0, startup_s: float = 120.0, rtf: float | None = None,
                 progress_every_s: float = 10.0, print_fn=print, faults: FaultSchedule | None = None,
                 supervisor=None, feed=None, status: StartupStatus | None = None):
        self.s = session
        self.world = world
        self.rec = recorder
        self.engine = Lockstep(world, recorder, accept_late=rtf is not None, feed=feed)
        self.out_dir = out_dir
        self.liveness_s = liveness_s
        self.startup_s = startup_s
        self.rtf = rtf
        self.progress_every_s = progress_every_s
        self.print = print_fn
        self.q: queue.SimpleQueue = queue.SimpleQueue()
        self.last_reply: dict[int, float] = {}  # node -> wall time of its last reply to the tick then current
        self.joining: set[str] = set()  # liveliness keys of nodes up whose subscriptions are not routed yet
        # faults (world/faults.py): the schedule, and the supervisor's answers (lines on ``supervisor``,
        # the world's stdin under relaymap run) to the signals asked of it
        self.faults = faults or FaultSchedule([])
        self.supervisor = supervisor
        self.acks: set[int] = set()
        self._fault_ids = 0
        self.console = OperatorConsole()  # relaymap ctl: status, pause, resume, home (world/operator.py)
        self._tick_open = False  # a tick's inputs are out and its step not yet taken (world/operator.py RunView)
        self.status = status  # the start-up status the nodes hear until the first tick (world/startup.py)

    # ---------------------------------------------------------------- callbacks (enqueue only)

    # one subscriber for everything the world reads: a single callback thread keeps each sender's
    # messages in the order it sent them (separate subscribers each get their own thread, and then a
    # central's End could overtake its last TxBatch and make the run end a tick late)
    def _on_sample(self, sample) -> None:
        decoded = self.engine.decode(str(sample.key_expr), sample.payload)  # sized before it is copied
        if decoded is not None:
            self.q.put(decoded)

    def _on_alive(self, sample) -> None:
        self.q.put(("alive", str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT))

    def _on_operator(self, query) -> None:
        """The operator's request: decoded (bounded) here, answered from the tick loop's thread, which
        owns the run's state; the query stays open until then."""
        try:
            cmd = decode(query.payload.to_bytes() if query.payload is not None else b"", OperatorCommand)
        except FrameError as e:
            self.world.rejects.reject(keys.CONTROL_OPERATOR, e.reason)
            return  # unanswered: the asker's query times out
        self.q.put(("operator", query, cmd.command))

    def _read_supervisor(self) -> None:
        for line in self.supervisor:
            if line.startswith(faultlib.ACK) and line[len(faultlib.ACK):].strip().isdigit():
                self.q.put(("ack", int(line[len(faultlib.ACK):]), None))

    def run(self) -> dict | None:
        s = self.s
        if self.supervisor is not None:
            threading.Thread(target=self._read_supervisor, daemon=True).start()
        subs = [
            s.declare_subscriber(keys.PREFIX + "/**", self._on_sample),
            s.liveliness().declare_subscriber(keys.ALIVE_ALL, self._on_alive, history=True),
            s.declare_queryable(keys.CONTROL_OPERATOR, self._on_operator),
        ]

        def pub(key):
            # remote only: the world's own subscriber must not hear its own clock and deliveries
            return s.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK,
                                       allowed_destination=zenoh.Locality.REMOTE)

        out_keys = [keys.EVAL_TRUTH, keys.CLOCK, keys.CONTROL_HOME, keys.CONTROL_PAUSED,
                    *(keys.radio_rx(n) for n in self.engine.expected),
                    *(keys.sensors(n) for n in self.world.robots)]
        self.pubs = {key: pub(key) for key in out_keys}
        t_wall0 = time.monotonic()
        try:
            if not self._wait_for_nodes():
                return None
            t_wall0 = time.monotonic()
            self._ticks(t_wall0)
            # the wall time the operator held the clock is no part of the run's speed
            return self._finish(time.monotonic() - t_wall0 - self.console.held_s())
        finally:
            for sub in subs:
                sub.undeclare()

    # ---------------------------------------------------------------- phases

    def _put(self, outputs) -> None:
        for key, data in outputs:
            self.pubs[key].put(data)

    def _drain(self, timeout: float) -> bool:
        """Hand one queued message to the engine (waiting up to ``timeout``); False if none came."""
        try:
            kind, key, msg = self.q.get(timeout=max(timeout, 0.0))
        except queue.Empty:
            return False
        if kind == "ack":
            self.acks.add(key)
            return True
        if kind == "operator":
            self._answer(key, msg)
            return True
        if kind == "alive":
            if msg:  # admitted at the next tick's start, once its subscriptions are routed
                self.joining.add(key)
                return True
            self.joining.discard(key)
        replied = self.engine.handle(kind, key, msg)
        if replied is not None:
            self.last_reply[replied] = time.monotonic()
        return True

    def _answer(self, query, command: str) -> None:
        w, rec = self.world, self.rec
        holds = (w.t + w.dt, w.tick + 1) if self._tick_open else (w.t, w.tick)
        view = RunView(rec.scenario.name, w.t, w.tick, rec.iteration_started, rec.coverage,
                       sorted(n for n in self.engine.live if n != 0), sorted(w.robots), self.engine.over, *holds)
        status = self.console.handle(command, view)
        if command != "status":
            self.print(f"world: operator {command}: {status.detail}", flush=True)
        try:
            query.reply(keys.CONTROL_OPERATOR, encode(status))
        except Exception as e:  # the asker gave up waiting
            log.warning("could not answer the operator's %s: %s", command, e)

    # ---------------------------------------------------------------- the operator's console

    PAUSED_EVERY_S = 5.0  # wall seconds between "paused" notes to the nodes while the clock is held

    def _operator_due(self) -> None:
        """Between ticks: hold the clock while the operator has paused the run (answering the console,
        and telling the nodes the world is there), then hand a "go home" to central ahead of the next
        tick's inputs."""
        if self.console.paused:
            note = self.pubs[keys.CONTROL_PAUSED]
            next_note = 0.0
            while self.console.paused:
                if time.monotonic() >= next_note:
                    note.put(encode(Paused(self.world.t)))
                    next_note = time.monotonic() + self.PAUSED_EVERY_S
                self._drain(0.2)
        if self.console.home_pending:
            self.pubs[keys.CONTROL_HOME].put(encode(Home(self.world.t)))
            self.console.home_sent(self.world.t)

    def _subscribed(self, node: int | None) -> bool:
        """Whether the router routes ``node``'s inputs to it yet. A node declares its subscriptions before
        its liveliness token, but the router may see the token first (with access control, always): a
        tick sent then would be lost, and the lockstep would wait for an answer that never comes."""
        if node not in self.engine.expected:
            return True  # not the world's to admit; the engine decides what to make of it
        wanted = [keys.radio_rx(node)] + ([keys.sensors(node)] if node in self.world.robots else [])
        return all(self.pubs[k].matching_status.matching for k in wanted)

    def _admit_joining(self) -> None:
        """Nodes whose token is up join the lockstep between ticks, once the router routes their inputs:
        a node let in during a tick would be waited for without having had that tick's inputs."""
        held = self.faults.held_out()
        for key in sorted(self.joining):
            if keys.node_from_key(key) not in held and self._subscribed(keys.node_from_key(key)):
                self.joining.discard(key)
                self.engine.handle("alive", key, True)

    def _wait_for_nodes(self) -> bool:
        """Wait until every node is up, ``startup_s`` wall seconds from the last one that came (so thirty
        processes starting slowly on a busy machine are not cut short), telling the nodes how it goes."""
        wait = NodeWait(len(self.engine.expected), self.startup_s)
        if self.status is not None:
            self.status.set("waiting", wait.detail())
        self.print(f"world: waiting for central and {len(self.world.robots)} robots "
                   f"(nodes {sorted(self.engine.expected)})", flush=True)
        try:
            while not self.engine.all_up():
                self._admit_joining()
                if wait.update(len(self.engine.alive & self.engine.expected)):
                    if self.status is not None:
                        self.status.set("waiting", wait.detail())
                    if wait.up < wait.expected:
                        self.print(f"world: {wait.detail()}", flush=True)
                if wait.expired():
                    missing = sorted(self.engine.expected - self.engine.alive)
                    self.print(f"world: nodes {missing} did not come up within {self.startup_s:.0f} s of the "
                               f"last one that did", flush=True)
                    return False
                self._drain(0.2)
        finally:
            if self.status is not None:
                self.status.stop()
        self.engine.start()
        return True

    def _ticks(self, t_wall0: float) -> None:
        w = self.world
        next_progress = 0.0  # the first report right away: it gives the caps (relaymap/progress.py)
        limits = w.scenario.limits
        while True:
            self._faults()
            self._operator_due()
            self._admit_joining()
            self._tick_open = True  # from its inputs to its step, a tick under way still ends
            self._put(self.engine.inputs())
            self._await_replies(t_wall0)
            self._put(self.engine.advance())
            self._tick_open = False
            if w.t >= next_progress:
                next_progress += self.progress_every_s
                wall = time.monotonic() - t_wall0
                # key=value, for relaymap/progress.py to parse and draw
                self.print(f"progress: t={w.t:.1f} iteration={self.rec.iterations} coverage={self.rec.coverage:.1f} "
                           f"wall={wall:.1f} rtf={w.t / max(wall, 1e-6):.2f} "
                           f"live={','.join(map(str, sorted(self.engine.live)))} "
                           f"cap_t={limits.max_sim_time_s:g} cap_iterations={limits.max_iterations}", flush=True)
            if self.engine.over is not None:
                self.print(f"world: {self.engine.over}", flush=True)
                return

    # ---------------------------------------------------------------- faults

    def _faults(self) -> None:
        """At the start of a tick: the faults due now take their node out, after the supervisor has sent
        the signal; a node due back is waited for, the clock held, until it is in again."""
        w = self.world
        for f in self.faults.due(w.t, self.rec.iteration_started):
            self.print(f"world: fault {f.spec()} at sim {w.t:.1f} s", flush=True)
            self.engine.fault_down(f.node, f.spec())  # first: its token vanishes while the signal is sent
            self._signal(f, "stop" if f.action == "stop" else "kill")
        self.engine.held_out = self.faults.held_out()
        for f in self.faults.back(w.t):
            if f.action == "stop":
                self._signal(f, "cont")
            self._await_back(f)
        self.engine.held_out = self.faults.held_out()

    def _signal(self, fault, signal: str) -> None:
        """Ask the supervisor to send ``signal`` to ``fault``'s node, and wait (wall clock) until it has."""
        self._fault_ids += 1
        fid = self._fault_ids
        self.print(faultlib.request(fid, signal, fault), flush=True)
        deadline = time.monotonic() + self.startup_s
        while fid not in self.acks and time.monotonic() < deadline:
            self._drain(0.2)
        if fid not in self.acks:
            log.error("the supervisor did not carry out %s (%s) within %.0f s", fault.spec(), signal, self.startup_s)

    def _await_back(self, fault) -> None:
        """Hold the clock until ``fault``'s node is in the lockstep again (its token up and its inputs
        routed), at most ``startup_s`` wall seconds: then it comes in whenever it comes."""
        node, key = fault.node, keys.alive(fault.node)
        deadline = time.monotonic() + self.startup_s
        while time.monotonic() < deadline:
            up = key in self.joining or node in self.engine.alive  # a restarted node's new token, or the old one
            if up and self._subscribed(node):
                self.joining.discard(key)
                self.engine.handle("alive", key, True)
                return
            self._drain(0.2)
        self.print(f"world: node {node} did not come back within {self.startup_s:.0f} s of {fault.spec()}; "
                   f"going on without it", flush=True)

    def _await_replies(self, t_wall0: float) -> None:
        w = self.world
        if self.rtf:
            deadline = t_wall0 + self.console.held_s() + (w.t + w.dt) / self.rtf  # a pause shifts the pace
            while time.monotonic() < deadline:
                self._drain(deadline - time.monotonic())
            return
        # a node's timer runs from the later of this tick's start and its own last reply or "working"
        # note: nothing else it or anyone else sends resets it; a node working on one tick for
        # STEP_CAP_S is dropped all the same (it is stuck, not slow)
        asked = time.monotonic()
        while True:
            waiting = self.engine.waiting()
            if not waiting:
                return
            self._drain(0.5)
            now = time.monotonic()
            for n in sorted(self.engine.waiting()):
                if (now - max(asked, self.last_reply.get(n, asked)) > self.liveness_s
                        or now - asked > self.STEP_CAP_S):
                    log.warning("node %d silent for %.0f s (or working on one tick for %.0f s) at tick %d: "
                                "dropped from lockstep", n, self.liveness_s, self.STEP_CAP_S, w.tick)
                    self.print(f"world: node {n} stopped answering; continuing without it", flush=True)
                    self.engine.drop(n)

    def _finish(self, wall_s: float) -> dict:
        key, data = self.engine.shutdown()
        self.s.put(key, data, congestion_control=zenoh.CongestionControl.BLOCK,
                   allowed_destination=zenoh.Locality.REMOTE)
        # collect every node's final stats (and central's final map) before writing results
        deadline = time.monotonic() + 5.0
        while time.monotonic() < deadline and self.engine.stats_missing():
            self._drain(0.1)
        while self._drain(0.3):
            pass
        self.rec.operator = self.console.record()
        return self.engine.result(self.out_dir, wall_s)
