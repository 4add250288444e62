"""The launcher's supervision of central and the robots: restart what crashes, carry out the faults.

A node process that exits with an error while the run goes on is started again from its saved state
(``--resume``, protocol/snapshot.py), at most ``max_restarts`` times per node; the crash stays on the
run's record (relaymap/outcome.py judges it). A node that gave up on a silent world (exit code
EXIT_GAVE_UP, protocol/patience.py) is not restarted: a restart would wait for the same world, so the
run is over, and ``on_give_up(name)`` tells the launcher to stop everything. The faults of the experiment (world/faults.py) are asked
for by the world, which owns the clock, as lines on its stdout; the supervisor sends the signal,
restarts the node if the fault brings it back, and answers on the world's stdin.
"""
from __future__ import annotations

import logging
import os
import signal
import subprocess
import threading
import time
from dataclasses import dataclass, field

from protocol.patience import EXIT_GAVE_UP
from world import faults as faultlib

log = logging.getLogger("relaymap")

SIGNALS = {"kill": signal.SIGKILL, "stop": signal.SIGSTOP, "cont": signal.SIGCONT}


@dataclass
class NodeProcess:
    name: str  # "central", "robot2"
    module: str
    args: list
    state: object  # its --state path (pathlib.Path)
    proc: subprocess.Popen | None = None
    crashes: list = field(default_factory=list)  # exit codes of the crashed instances
    fault_kills: int = 0  # instances killed by a fault: part of the experiment, not a failure
    lost: bool = False  # killed by a fault that does not bring it back


class Supervisor:
    def __init__(self, spawn, print_fn=print, max_restarts: int = 3, poll_s: float = 0.5, on_give_up=None):
        """``spawn(name, module, args) -> Popen`` starts a process (the launcher's, with its log file);
        ``on_give_up(name)`` is called (from the watching thread) when a node gives up on the world."""
        self.spawn = spawn
        self.on_give_up = on_give_up
        self.gave_up: list[str] = []  # nodes that gave up on a silent world, in order
        self.print = print_fn
        self.max_restarts = max_restarts
        self.poll_s = poll_s
        self.nodes: dict[int, NodeProcess] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def start_node(self, node: int, name: str, module: str, args: list, state) -> None:
        n = NodeProcess(name, module, list(args), state)
        n.proc = self.spawn(name, module, n.args)
        self.nodes[node] = n

    def _restart(self, n: NodeProcess) -> None:
        resume = ["--resume"] if n.state is not None and os.path.exists(n.state) else []
        n.proc = self.spawn(n.name, n.module, [*n.args, *resume])

    # ---------------------------------------------------------------- crashes

    def watch(self) -> None:
        """Restart crashed nodes until ``stop_watching``."""
        self._thread = threading.Thread(target=self._watch, daemon=True)
        self._thread.start()

    def stop_watching(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)

    def _watch(self) -> None:
        while not self._stop.wait(self.poll_s):
            with self._lock:
                for n in self.nodes.values():
                    rc = n.proc.poll()
                    if rc is None or rc == 0 or n.lost or n.name in self.gave_up:
                        continue
                    if rc == EXIT_GAVE_UP:
                        self.gave_up.append(n.name)
                        self.print(f"relaymap: {n.name} gave up waiting for the world (exit code {rc}); "
                                   f"stopping every process")
                        if self.on_give_up is not None:
                            self.on_give_up(n.name)
                        continue
                    n.crashes.append(rc)
                    if len(n.crashes) > self.max_restarts:
                        if len(n.crashes) == self.max_restarts + 1:
                            self.print(f"relaymap: {n.name} exited with code {rc}; it has been restarted "
                                       f"{self.max_restarts} times, not again")
                        continue
                    self.print(f"relaymap: {n.name} exited with code {rc}; restarting it from its saved state "
                               f"({len(n.crashes)} of {self.max_restarts})")
                    self._restart(n)

    # ---------------------------------------------------------------- faults

    def carry_out(self, line: str) -> str | None:
        """Act on a line of the world's stdout if it is a fault request; the answer for its stdin."""
        req = faultlib.parse_request(line)
        if req is None:
            return None
        n = self.nodes.get(req["node"])
        if n is None:
            log.error("fault request for unknown node %s", req["node"])
            return f"{faultlib.ACK}{req['id']}\n"
        with self._lock:
            p = n.proc
            if p.poll() is None:
                try:
                    os.killpg(p.pid, SIGNALS[req["signal"]])
                except ProcessLookupError:
                    pass
            if req["signal"] == "kill":
                p.wait()
                n.fault_kills += 1
                if req["restart"]:
                    self._restart(n)
                else:
                    n.lost = True
        self.print(f"relaymap: {req['spec']}: {req['signal']} sent to {n.name}"
                   + (", restarting it from its saved state" if req["restart"] else ""))
        return f"{faultlib.ACK}{req['id']}\n"

    # ---------------------------------------------------------------- the record

    def processes(self) -> list[subprocess.Popen]:
        return [n.proc for n in self.nodes.values()]

    def failed(self) -> dict[str, int]:
        """Nodes that crashed (unasked) during the run, or whose last instance failed: name -> exit code."""
        out = {}
        for n in self.nodes.values():
            rc = n.proc.poll()
            if n.crashes:
                out[n.name] = n.crashes[0]
            elif rc not in (None, 0) and not n.lost:
                out[n.name] = rc
        return out

    def record(self) -> dict:
        """What supervision did, for result.json: crashes restarted and fault kills, per node."""
        return {n.name: {"crashes": list(n.crashes), "fault_kills": n.fault_kills, "lost": n.lost}
                for n in self.nodes.values() if n.crashes or n.fault_kills}


def wait_all(procs, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and any(p.poll() is None for p in procs):
        time.sleep(0.1)
