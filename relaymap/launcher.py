"""Start the world, central and N robots as OS processes, follow the run, and stop them all cleanly."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

from protocol import access
from relaymap.outcome import EXIT_ABNORMAL, EXIT_INTERRUPTED, EXIT_NO_RESULT, EXIT_OK, judge
from relaymap.supervisor import Supervisor, wait_all

CAP_FLAGS = ("--max-sim-time", "--max-iterations")
# the same caps given as scenario overrides (--set limits.max_sim_time_s=...)
CAP_FIELDS = {"limits.max_sim_time_s": "--max-sim-time", "limits.max_iterations": "--max-iterations"}


def user_caps(world_args: list[str]) -> set[str]:
    """The cap flags the command line gave, directly or as ``--set limits.<cap>=...``."""
    caps = {f for f in CAP_FLAGS if f in world_args}
    for flag, value in zip(world_args, world_args[1:]):
        if flag == "--set" and value.partition("=")[0].strip() in CAP_FIELDS:
            caps.add(CAP_FIELDS[value.partition("=")[0].strip()])
    return caps


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_port(port: int, proc: subprocess.Popen, timeout_s: float) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            return False
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.settimeout(0.2)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return True
        time.sleep(0.1)
    return False


def router_groups(robots: int, routers: int) -> list[tuple[int, ...]]:
    """Robots 1..``robots`` split into ``routers`` contiguous groups as even as can be, the larger first:
    the first group connects to the world's router, each other one to a host router of its own."""
    if not 1 <= routers <= max(robots, 1):
        raise ValueError(f"{routers} routers for {robots} robots: each router needs at least one robot")
    size, extra = divmod(robots, routers)
    groups, start = [], 1
    for g in range(routers):
        n = size + (1 if g < extra else 0)
        groups.append(tuple(range(start, start + n)))
        start += n
    return groups


def _terminate(p: subprocess.Popen) -> None:
    """SIGTERM ``p``'s process group if it still runs (SIGCONT first, should a fault have stopped it)."""
    if p.poll() is None:
        try:
            os.killpg(p.pid, signal.SIGCONT)
            os.killpg(p.pid, signal.SIGTERM)
        except ProcessLookupError:
            pass


class Launcher:
    def __init__(self, world_args: list[str], robots: int, out_dir: Path, port: int | None = None,
                 log_level: str = "INFO", print_fn=print, auth: bool = True, zenoh_config: Path | None = None,
                 routers: int = 1):
        # host routers (protocol/router.py) beside the world's, each carrying a share of the team, as on
        # several hosts (docs/deployment.md): {name: robots}
        self.host_routers = {f"host{g + 1}": ids for g, ids in enumerate(router_groups(robots, routers)) if g}
        self.world_args = world_args
        self.zenoh_args = ["--zenoh-config", str(zenoh_config)] if zenoh_config is not None else []
        self.auth = auth
        self.robots = robots
        self.out = out_dir
        self.port = port or free_port()
        self.log_level = log_level
        self.print = print_fn
        self.procs: dict[str, list[subprocess.Popen]] = {}  # every instance started, restarts included
        self.supervisor = Supervisor(self._spawn, print_fn, on_give_up=self._stop_world)
        self._logs = []

    def _spawn(self, name: str, module: str, args: list[str], capture: bool = False) -> subprocess.Popen:
        logs = self.out / "logs"
        logs.mkdir(parents=True, exist_ok=True)
        log = open(logs / f"{name}.log", "a" if name in self.procs else "w")  # a restart appends
        self._logs.append(log)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        cmd = [sys.executable, "-m", module, *args, "--log-level", self.log_level, *self.zenoh_args]
        # the world's stdout carries its progress and its fault requests; its stdin the supervisor's answers
        p = subprocess.Popen(cmd, stdout=subprocess.PIPE if capture else log, stderr=log, env=env,
                             stdin=subprocess.PIPE if capture else subprocess.DEVNULL, start_new_session=True,
                             text=True)
        self.procs.setdefault(name, []).append(p)
        return p

    def _stop_world(self, name: str) -> None:
        """A node gave up on the world: end the world too (SIGTERM), which ends the run; run() reports it."""
        for p in self.procs.get("world", []):
            _terminate(p)

    def _all(self) -> list[subprocess.Popen]:
        return [p for ps in self.procs.values() for p in ps]

    def stop_all(self, grace_s: float = 8.0) -> None:
        """SIGTERM every child still running (SIGCONT first, should a fault have stopped it), then SIGKILL
        what is left: no orphans."""
        self.supervisor.stop_watching()
        for p in self._all():
            _terminate(p)
        deadline = time.monotonic() + grace_s
        for p in self._all():
            try:
                p.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                try:
                    os.killpg(p.pid, signal.SIGKILL)
                except ProcessLookupError:
                    pass
                p.wait()
        for f in self._logs:
            f.close()

    def run(self) -> int:
        endpoint = f"tcp/127.0.0.1:{self.port}"
        interrupted = {"flag": False}

        def on_signal(signum, frame):
            interrupted["flag"] = True
            raise KeyboardInterrupt

        old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
        own = self._credentials()
        hosts = [a for name, ids in self.host_routers.items() for a in ("--router", f"{name}={','.join(map(str, ids))}")]
        try:
            world = self._spawn("world", "world", [*self.world_args, "--listen", endpoint, "--out", str(self.out),
                                                   "--supervised", *hosts, *own["world"]], capture=True)
            if not wait_port(self.port, world, 60.0):
                self.print(f"relaymap: the world did not start; see {self.out / 'logs' / 'world.log'}")
                self._echo_world(world)
                return EXIT_NO_RESULT
            creds = f" --credentials {self.out / 'credentials' / 'operator.cred'}" if self.auth else ""
            self.print(f"relaymap: control it with relaymap ctl --port {self.port}{creds} status|pause|resume|home")
            via = self._start_host_routers(endpoint, own)
            if via is None:
                return EXIT_NO_RESULT
            state = self.out / "state"
            sup = self.supervisor
            sup.start_node(0, "central", "central", ["--connect", endpoint, "--out", str(self.out),
                                                     "--state", str(state / "central.pkl"), *own[0]],
                           state / "central.pkl")
            for i in range(1, self.robots + 1):
                sup.start_node(i, f"robot{i}", "agents", ["--id", str(i), "--connect", via.get(i, endpoint),
                                                          "--state", str(state / f"robot{i}.pkl"), *own[i]],
                               state / f"robot{i}.pkl")
            sup.watch()
            self._echo_world(world)
            rc = world.wait()
            sup.stop_watching()
            if sup.gave_up:
                self.print(f"relaymap: the run was stopped because {', '.join(sup.gave_up)} gave up waiting for "
                           f"the world; see {self.out / 'logs'}")
                return EXIT_NO_RESULT
            if rc != 0:
                self.print(f"relaymap: the world exited with code {rc}; see {self.out / 'logs'}")
                return rc
            # give the others a moment to exit on the world's shutdown message
            wait_all(sup.processes(), 10.0)
            failed = sup.failed()
            if failed:
                self.print(f"relaymap: these processes failed during the run: {', '.join(sorted(failed))} "
                           f"(logs in {self.out / 'logs'})")
            return self._summary(failed)
        except KeyboardInterrupt:
            self.print("relaymap: interrupted, stopping every process")
            return EXIT_INTERRUPTED
        finally:
            self.stop_all()
            for s, h in old.items():
                signal.signal(s, h)

    def _start_host_routers(self, world_endpoint: str, own: dict) -> dict[int, str] | None:
        """Start each host router on a free port, linked to the world's router; {robot: the endpoint it
        connects to} for the robots they carry, or None when one did not come up."""
        via = {}
        for name, ids in self.host_routers.items():
            port = free_port()
            proc = self._spawn(f"router-{name}", "protocol.router", [
                "--name", name, "--robots", ",".join(map(str, ids)), "--connect", world_endpoint,
                "--listen", f"tcp/127.0.0.1:{port}", *own[name]])
            if not wait_port(port, proc, 60.0):
                self.print(f"relaymap: the router {name} did not start; see {self.out / 'logs' / f'router-{name}.log'}")
                return None
            via |= {i: f"tcp/127.0.0.1:{port}" for i in ids}
        return via

    def _credentials(self) -> dict:
        """Each process's authentication flags: fresh credentials for this run in OUT/credentials, one
        user per process, each process handed only its own; with ``auth`` off, an open router."""
        nodes = range(0, self.robots + 1)
        if not self.auth:
            return {"world": ["--no-auth"], **{n: [] for n in nodes}, **{h: ["--no-auth"] for h in self.host_routers}}
        creds = access.write_run_credentials(
            self.out / "credentials", access.new_credentials(range(1, self.robots + 1), self.host_routers),
            self.host_routers)
        return {"world": ["--users", str(creds["dictionary"]), "--credentials", str(creds[access.WORLD_USER])],
                **{n: ["--credentials", str(creds[access.user_for(n)])] for n in nodes},
                **{h: ["--users", str(creds[f"dictionary-{h}"]), "--credentials", str(creds[access.router_user(h)])]
                   for h in self.host_routers}}

    def _echo_world(self, world: subprocess.Popen) -> None:
        """Show the world's progress reports (a bar on a terminal, else plain lines: relaymap/progress.py)
        and pass its other lines through while it runs, and carry out the faults it asks for
        (relaymap/supervisor.py), answering on its stdin."""
        from relaymap.progress import RunProgress, parse

        assert world.stdout is not None and world.stdin is not None
        shown = RunProgress(sys.stdout, self.print)
        try:
            for line in world.stdout:
                answer = self.supervisor.carry_out(line)
                if answer is None:
                    report = parse(line)
                    if report is not None:
                        shown.update(report)
                    else:
                        shown.write(line.rstrip())
                    continue
                try:
                    world.stdin.write(answer)
                    world.stdin.flush()
                except (BrokenPipeError, OSError):
                    pass
        finally:
            shown.close()

    def _summary(self, failed: dict[str, int]) -> int:
        """Print the run's figures, and judge whether they are a result (relaymap.outcome): the verdict
        goes into result.json as ``outcome`` and decides the exit code."""
        path = self.out / "result.json"
        if not path.exists():
            self.print(f"relaymap: no result was written; see {self.out / 'logs'}")
            return EXIT_NO_RESULT
        r = json.loads(path.read_text())
        outcome = judge(r.get("end_reason"), failed, user_caps(self.world_args))
        r["outcome"] = outcome.to_dict()
        r["supervision"] = self.supervisor.record()
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(json.dumps(r, indent=2) + "\n")
        os.replace(tmp, path)
        radio = r["radio"]
        self.print("")
        self.print(f"relaymap: {r['scenario']}, {r['robots']} robots, range {r['range_m']} m, seed {r['seed']}: "
                   f"{r['iterations']} iterations, completion {r['completion_pct']:.1f} %")
        self.print(f"  ended: {r.get('end_reason')}; sim {r['sim_time_s']:.0f} s in {r['wall_time_s']:.0f} s wall "
                   f"(real-time factor {r.get('real_time_factor')})")
        self.print(f"  radio: {radio['sent']} frames sent, {radio['delivered']} delivered, "
                   f"{radio['dropped_range']} dropped for range, {radio['relayed']} relayed, max hops {radio['max_hops']}")
        other = {k[len("dropped_"):]: v for k, v in radio.items() if k.startswith("dropped_") and k != "dropped_range" and v}
        if other or radio.get("delayed"):
            self.print(f"  radio impairments: dropped {other or 'nothing else'}; {radio.get('delayed', 0)} receptions "
                       f"delayed, mean delay {radio.get('mean_delay_s')} s")
        self.print(f"  results: {path}, {self.out / 'map.yaml'}, {self.out / 'final.png'}")
        if "--record" in self.world_args and (self.out / "run.mcap").exists():  # docs/recording.md
            self.print(f"  recording: {self.out / 'run.mcap'} (relaymap render {self.out} makes a video of it)")
        if not outcome.ok:
            for problem in outcome.problems:
                self.print(f"relaymap: not a valid result: {problem}")
            return EXIT_ABNORMAL
        return EXIT_OK
