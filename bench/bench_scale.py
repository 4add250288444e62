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
"""
from __future__ import annotations

import argparse
import json
import os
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


def run_one(scenario: str, robots: int, range_m: float, seed: int, max_sim_time: float, out: Path) -> dict:
    cmd = [sys.executable, "-c", "import sys; from relaymap.cli import main; sys.exit(main())", "run",
           "--scenario", scenario, "--robots", str(robots), "--range", str(range_m), "--seed", str(seed),
           "--max-sim-time", str(max_sim_time), "--out", str(out)]
    t0 = time.monotonic()
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env=dict(os.environ, PYTHONPATH=str(ROOT)))
    sampler = Sampler(proc.pid)
    sampler.start()
    text = proc.communicate()[0]
    sampler.stop.set()
    sampler.join()
    wall = time.monotonic() - t0
    path = out / "result.json"
    if not path.exists():
        raise SystemExit(f"bench_scale: {robots} robots: no result (exit {proc.returncode}):\n{text[-3000:]}")
    r = json.loads(path.read_text())
    sim = r["sim_time_s"]
    cpu = {k: 0.0 for k in KINDS}
    rss = {k: 0 for k in KINDS}
    count = {k: 0 for k in KINDS}
    for kind, cpu_s, peak in sampler.last.values():
        cpu[kind] += cpu_s
        rss[kind] = max(rss[kind], peak)
        count[kind] += 1
    radio_bytes = sum(r["bytes_by_type"].values())
    beacon = r["bytes_by_type"].get("beacon", 0)
    return {
        "robots": robots, "sim_s": sim, "wall_s": round(wall, 1), "iterations": r["iterations"],
        "completion_pct": r["completion_pct"],
        "cpu_per_sim_s": round(sum(cpu.values()) / sim, 3),
        "cpu_per_sim_s_by_kind": {k: round(v / sim, 3) for k, v in cpu.items()},
        "agent_cpu_per_robot_per_sim_s": round(cpu["agents"] / sim / robots, 3),
        "peak_rss_mib": {k: round(v / 2 ** 20, 1) for k, v in rss.items()},
        "processes": count,
        "deliveries_per_sim_s": round(r["radio"]["delivered"] / sim, 1),
        "beacon_bytes_per_node_per_sim_s": round(beacon / sim / (robots + 1), 1),
        "beacon_share": round(beacon / radio_bytes, 3) if radio_bytes else 0.0,
        "real_time_factor": round(sim / wall, 3),
    }


def table(rows: list[dict]) -> str:
    base = rows[0]

    def ratio(a, b):
        return f"{a / b:.2f}x" if b else "-"

    head = ("robots | CPU-s/sim-s (world, central, agents) | agent CPU-s/robot/sim-s | peak RSS MiB world/central/agent"
            " | deliveries/sim-s | beacon B/node/sim-s | beacon share | RTF | iterations, completion")
    lines = [head, "-" * len(head)]
    for r in rows:
        k = r["cpu_per_sim_s_by_kind"]
        m = r["peak_rss_mib"]
        lines.append(
            f"{r['robots']:>6} | {r['cpu_per_sim_s']:.2f} ({k['world']:.2f}, {k['central']:.2f}, {k['agents']:.2f})"
            f" [{ratio(r['cpu_per_sim_s'], base['cpu_per_sim_s'])}]"
            f" | {r['agent_cpu_per_robot_per_sim_s']:.3f} [{ratio(r['agent_cpu_per_robot_per_sim_s'], base['agent_cpu_per_robot_per_sim_s'])}]"
            f" | {m['world']:.0f}/{m['central']:.0f}/{m['agents']:.0f}"
            f" | {r['deliveries_per_sim_s']:.0f} [{ratio(r['deliveries_per_sim_s'], base['deliveries_per_sim_s'])}]"
            f" | {r['beacon_bytes_per_node_per_sim_s']:.0f} [{ratio(r['beacon_bytes_per_node_per_sim_s'], base['beacon_bytes_per_node_per_sim_s'])}]"
            f" | {100 * r['beacon_share']:.0f} % | {r['real_time_factor']:.2f}"
            f" | {r['iterations']}, {r['completion_pct']:.1f} %")
    return "\n".join(lines)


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
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        base = a.keep or Path(tmp)
        for n in a.robots:
            print(f"bench_scale: {a.scenario}, {n} robots at {a.range_m} m, {a.max_sim_time} s sim ...", flush=True)
            rows.append(run_one(a.scenario, n, a.range_m, a.seed, a.max_sim_time, base / f"n{n}"))
            print(json.dumps(rows[-1]), flush=True)
    print(table(rows))
    if a.json:
        a.json.write_text(json.dumps(rows, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
