"""Scale bench: whole swarms of real processes at growing team sizes, the smallest team as the baseline.

For each team size it runs ``relaymap run --scenario S --robots N --range R --seed 1 --max-sim-time T``
(real OS processes, real Zenoh sessions, the radio through the world) and samples every process of the
run from /proc while it runs: CPU seconds (user + system) and peak RSS (VmHWM) per process, grouped by
kind (world, central, agent). It prints, per team size:

- CPU seconds per sim second, whole run and per kind, and per robot for the agents;
- peak RSS per kind (the largest process of the kind);
- radio deliveries per sim second, beacon bytes per node per sim second, beacon share of radio bytes;
- the real-time factor (sim seconds per wall second);

and each figure against the first team size as a ratio, since this machine is shared and noisy and CPU
seconds per sim second is steadier than wall time. One run at a time: the runs are the load.

    python bench/bench_scale.py --scenario office --robots 4 10 20 30 --max-sim-time 60
    python bench/bench_scale.py --scenario campus --robots 4 30 --max-sim-time 120 --json /tmp/scale.json

The sampling misses at most one sampling period (0.5 s) of CPU at a process's end; runs of a minute of
sim time or more keep that under a few per cent.

A run stopped by Ctrl-C or SIGTERM (a campus run can take hours), or one that ends without result.json,
still prints what was sampled up to then: CPU and RSS per kind, with sim time, iterations and coverage
from its last progress line, and how it ended. The radio figures need result.json and are left out.
The bench then stops (exit status 130 when interrupted, 1 when a run failed).
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TICKS = os.sysconf("SC_CLK_TCK")
KINDS = ("world", "central", "agents")


def _children(root: int) -> list[int]:
    """Every descendant of ``root`` (from /proc's parent links)."""
    parent = {}
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as f:
                    parent[int(d)] = int(f.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
    out, todo = [], [root]
    while todo:
        p = todo.pop()
        kids = [c for c, pp in parent.items() if pp == p]
        out += kids
        todo += kids
    return out


def _kind(pid: int) -> str | None:
    """world / central / agents, from the process's ``python -m MODULE`` command line."""
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            argv = f.read().split(b"\0")
    except OSError:
        return None
    for a, b in zip(argv, argv[1:]):
        if a == b"-m" and b.decode() in KINDS:
            return b.decode()
    return None


def _sample(pid: int) -> tuple[float, int] | None:
    """(CPU seconds so far, peak RSS in bytes) of one process."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        with open(f"/proc/{pid}/status") as f:
            hwm = next((int(line.split()[1]) * 1024 for line in f if line.startswith("VmHWM:")), 0)
    except (OSError, StopIteration):
        return None
    return (int(fields[11]) + int(fields[12])) / TICKS, hwm


class Sampler(threading.Thread):
    """Samples a run's processes every ``period_s``; keeps each process's last CPU and peak RSS."""

    def __init__(self, root: int, period_s: float = 0.5):
        super().__init__(daemon=True)
        self.root, self.period_s = root, period_s
        self.last: dict[int, tuple[str, float, int]] = {}  # pid -> (kind, cpu_s, peak_rss)
        self.stop = threading.Event()

    def run(self) -> None:
        while not self.stop.is_set():
            for pid in _children(self.root):
                kind = self.last[pid][0] if pid in self.last else _kind(pid)
                s = _sample(pid) if kind else None
                if s is not None:
                    self.last[pid] = (kind, s[0], max(s[1], self.last.get(pid, (kind, 0, 0))[2]))
            self.stop.wait(self.period_s)


# ``relaymap run``'s plain progress line (relaymap/progress.py ``Progress.plain``), for a run that ends
# without result.json: how far it got.
PLAIN_PROGRESS = re.compile(r"progress: iteration (\d+) \| coverage\s+([\d.]+) % \| sim\s+([\d.]+)")


def run_one(scenario: str, robots: int, range_m: float, seed: int, max_sim_time: float, out: Path) -> dict:
    """One run's figures. A run stopped by Ctrl-C or SIGTERM, or one that ends without result.json, still
    gives what was sampled up to then, with sim time, iteration and coverage from its last progress line
    and ``ended`` saying why (radio figures need result.json: None)."""
    cmd = [sys.executable, "-c", "import sys; from relaymap.cli import main; sys.exit(main())", "run",
           "--scenario", scenario, "--robots", str(robots), "--range", str(range_m), "--seed", str(seed),
           "--max-sim-time", str(max_sim_time), "--out", str(out)]
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)))
    sampler = Sampler(proc.pid)
    sampler.start()
    tail = collections.deque(maxlen=200)
    last = None
    ended = None
    try:
        for line in proc.stdout:
            tail.append(line)
            last = PLAIN_PROGRESS.match(line) or last
        proc.wait()
    except KeyboardInterrupt:
        ended = "interrupted"
        for sig in (signal.SIGINT, signal.SIGTERM):        # a second Ctrl-C must not cut the report short
            signal.signal(sig, signal.SIG_IGN)
        proc.terminate()                                   # relaymap run stops every process it started
        try:
            proc.wait(60.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    sampler.stop.set()
    sampler.join()
    wall = time.monotonic() - t0
    path = out / "result.json"
    if ended is None and not path.exists():
        ended = f"no result (exit {proc.returncode})"
    if ended is not None:
        if last is None:
            raise SystemExit(f"bench_scale: {robots} robots: {ended}, before any progress:\n{''.join(tail)[-3000:]}")
        print("".join(tail)[-3000:], end="", file=sys.stderr)
        r = {"sim_time_s": float(last.group(3)), "iterations": int(last.group(1)),
             "completion_pct": float(last.group(2))}
    else:
        r = json.loads(path.read_text())
    sim = max(r["sim_time_s"], 1e-9)
    cpu = {k: 0.0 for k in KINDS}
    rss = {k: 0 for k in KINDS}
    count = {k: 0 for k in KINDS}
    for kind, cpu_s, peak in sampler.last.values():
        cpu[kind] += cpu_s
        rss[kind] = max(rss[kind], peak)
        count[kind] += 1
    row = {
        "robots": robots, "sim_s": r["sim_time_s"], "wall_s": round(wall, 1), "iterations": r["iterations"],
        "completion_pct": r["completion_pct"],
        "cpu_per_sim_s": round(sum(cpu.values()) / sim, 3),
        "cpu_per_sim_s_by_kind": {k: round(v / sim, 3) for k, v in cpu.items()},
        "agent_cpu_per_robot_per_sim_s": round(cpu["agents"] / sim / robots, 3),
        "peak_rss_mib": {k: round(v / 2 ** 20, 1) for k, v in rss.items()},
        "processes": count,
        "real_time_factor": round(sim / wall, 3),
    }
    if ended is not None:
        row.update(deliveries_per_sim_s=None, beacon_bytes_per_node_per_sim_s=None, beacon_share=None, ended=ended)
        return row
    radio_bytes = sum(r["bytes_by_type"].values())
    beacon = r["bytes_by_type"].get("beacon", 0)
    row.update(deliveries_per_sim_s=round(r["radio"]["delivered"] / sim, 1),
               beacon_bytes_per_node_per_sim_s=round(beacon / sim / (robots + 1), 1),
               beacon_share=round(beacon / radio_bytes, 3) if radio_bytes else 0.0)
    return row


def table(rows: list[dict]) -> str:
    """The figures a row each, each against the first row as a ratio; a run that ended without result.json
    has no radio figures ("-") and says how it ended."""
    base = rows[0]

    def ratio(a, b):
        return f"{a / b:.2f}x" if a is not None and b else "-"

    def fig(a, fmt):
        return "-" if a is None else format(a, fmt)

    head = ("robots | CPU-s/sim-s (world, central, agents) | agent CPU-s/robot/sim-s | peak RSS MiB world/central/agent"
            " | deliveries/sim-s | beacon B/node/sim-s | beacon share | RTF | iterations, completion")
    lines = [head, "-" * len(head)]
    for r in rows:
        k = r["cpu_per_sim_s_by_kind"]
        m = r["peak_rss_mib"]
        share = None if r["beacon_share"] is None else 100 * r["beacon_share"]
        lines.append(
            f"{r['robots']:>6} | {r['cpu_per_sim_s']:.2f} ({k['world']:.2f}, {k['central']:.2f}, {k['agents']:.2f})"
            f" [{ratio(r['cpu_per_sim_s'], base['cpu_per_sim_s'])}]"
            f" | {r['agent_cpu_per_robot_per_sim_s']:.3f} [{ratio(r['agent_cpu_per_robot_per_sim_s'], base['agent_cpu_per_robot_per_sim_s'])}]"
            f" | {m['world']:.0f}/{m['central']:.0f}/{m['agents']:.0f}"
            f" | {fig(r['deliveries_per_sim_s'], '.0f')} [{ratio(r['deliveries_per_sim_s'], base['deliveries_per_sim_s'])}]"
            f" | {fig(r['beacon_bytes_per_node_per_sim_s'], '.0f')} [{ratio(r['beacon_bytes_per_node_per_sim_s'], base['beacon_bytes_per_node_per_sim_s'])}]"
            f" | {fig(share, '.0f')} % | {r['real_time_factor']:.2f}"
            f" | {r['iterations']}, {r['completion_pct']:.1f} %" + (f" ({r['ended']})" if r.get("ended") else ""))
    return "\n".join(lines)


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--scenario", default="office")
    p.add_argument("--robots", type=int, nargs="+", default=[4, 10, 20, 30])
    p.add_argument("--range", dest="range_m", type=float, default=4.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--max-sim-time", type=float, default=60.0)
    p.add_argument("--json", type=Path, help="also write the figures here")
    p.add_argument("--keep", type=Path, help="keep each run's output under this folder")
    a = p.parse_args(argv)
    if any(n < 1 for n in a.robots):
        p.error("--robots: every team size must be at least 1")
    if a.max_sim_time <= 0:
        p.error("--max-sim-time must be positive")
    signal.signal(signal.SIGTERM, _interrupt)              # as Ctrl-C: the run in progress is stopped and reported
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        base = a.keep or Path(tmp)
        for n in a.robots:
            print(f"bench_scale: {a.scenario}, {n} robots at {a.range_m} m, {a.max_sim_time} s sim ...", flush=True)
            rows.append(run_one(a.scenario, n, a.range_m, a.seed, a.max_sim_time, base / f"n{n}"))
            print(json.dumps(rows[-1]), flush=True)
            if rows[-1].get("ended"):
                break                                      # the figures so far, then stop
    print(table(rows))
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2) + "\n")
    ended = rows[-1].get("ended")
    return 0 if ended is None else 130 if ended == "interrupted" else 1


if __name__ == "__main__":
    sys.exit(main())
