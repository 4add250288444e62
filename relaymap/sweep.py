"""``relaymap sweep``: one scenario over team sizes, radio ranges and seeds, each a full ``relaymap run``.

Every run is the real thing (world, central and N robots as processes over Zenoh, in its own folder with
its own result.json and logs); the sweep only starts them, at most ``jobs`` at a time, and then reads the
result files into ``summary.csv`` (one row per run), a table of the mean and the minimum over seeds
for each team size and range, and the plots drawn from summary.csv (relaymap/plots.py). Runs are in sim
time, so running several at once changes their wall time only, never their figures.
"""
from __future__ import annotations

import csv
import itertools
import json
import math
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from relaymap.launcher import free_port
from relaymap.progress import SweepProgress

__all__ = ["Run", "COLUMNS", "MESSAGE_TYPES", "parse_seeds", "plan", "row", "summarize", "write_summary", "sweep"]


@dataclass(frozen=True)
class Run:
    robots: int
    range_m: float
    seed: int

    @property
    def name(self) -> str:
        return f"n{self.robots}_r{self.range_m:g}_s{self.seed}"


# summary.csv, in this order: the run, then what its result.json says
COLUMNS = ["robots", "range_m", "seed", "status", "problems", "end_reason", "iterations", "completion_pct", "sim_time_s", "wall_time_s",
           "occupied_precision", "free_precision", "worst_ate_rmse_m", "worst_ate_max_m", "radio_max_hops",
           "radio_dropped_range", "radio_relayed", "rejected_frames"]
# radio bytes per message type (result.json bytes_by_type), one column each; any other type in bytes_other
MESSAGE_TYPES = ["map", "frontiers", "passdown", "choice", "completion", "placement", "beacon", "ack"]
COLUMNS += [f"bytes_{t}" for t in MESSAGE_TYPES] + ["bytes_other"]
# the cell's reach bound (world/reach_bound.py) and the run's completion as a share of it
COLUMNS += ["bound_pct", "completion_of_bound_pct"]
# who went where (docs/algorithms.md, "Policies"), and when the merged map first showed 90 %
COLUMNS += ["policy", "time_to_90_pct_s"]


def parse_seeds(items: list[str]) -> list[int]:
    """Seeds from ``["1", "3-5"]`` -> [1, 3, 4, 5] (ranges inclusive, order kept, repeats dropped).
    Raises ValueError naming the bad item."""
    out: list[int] = []
    for item in items:
        lo, sep, hi = item.partition("-")
        try:
            a, b = (int(lo), int(hi)) if sep else (int(item), int(item))
        except ValueError:
            raise ValueError(f"seed {item!r} is not an integer or a range like 1-10") from None
        if a < 0 or b < a:
            raise ValueError(f"seed {item!r}: seeds are >= 0 and a range goes up (1-10)")
        out += [s for s in range(a, b + 1) if s not in out]
    return out


def plan(robots: list[int], ranges: list[float], seeds: list[int]) -> list[Run]:
    """Every combination, team size slowest, seed fastest."""
    return [Run(n, r, s) for n, r, s in itertools.product(robots, ranges, seeds)]


def row(run: Run, result: dict, exit_code: int = 0, bound_pct: float | None = None) -> dict:
    """One summary.csv row from a run's result.json and its exit code: ``status`` is ok only for a run
    that ``relaymap run`` judged a valid result (relaymap.outcome). ``bound_pct``: the reach bound of the
    run's team size and range, if known."""
    outcome = result.get("outcome") or {"ok": exit_code == 0, "problems": []}
    problems = list(outcome.get("problems") or [])
    if exit_code != 0 and not problems:
        problems.append(f"relaymap run exited with code {exit_code}")
    ok = bool(outcome.get("ok")) and exit_code == 0
    ate = [a for a in (result.get("ate") or {}).values() if a.get("rmse_m") is not None]
    mq = result.get("map_quality") or {}
    radio = result.get("radio") or {}
    sent = result.get("bytes_by_type")
    by_type = {f"bytes_{t}": (None if sent is None else sent.get(t, 0)) for t in MESSAGE_TYPES}
    by_type["bytes_other"] = None if sent is None else sum(v for t, v in sent.items() if t not in MESSAGE_TYPES)
    return {
        "robots": run.robots, "range_m": run.range_m, "seed": run.seed,
        "status": "ok" if ok else "failed", "problems": "; ".join(problems),
        "end_reason": result.get("end_reason"), "iterations": result.get("iterations"),
        "completion_pct": result.get("completion_pct"), "sim_time_s": result.get("sim_time_s"),
        "wall_time_s": result.get("wall_time_s"),
        "occupied_precision": mq.get("occupied_precision"), "free_precision": mq.get("free_precision"),
        "worst_ate_rmse_m": max((a["rmse_m"] for a in ate), default=None),
        "worst_ate_max_m": max((a["max_m"] for a in ate), default=None),
        "radio_max_hops": radio.get("max_hops"), "radio_dropped_range": radio.get("dropped_range"),
        "radio_relayed": radio.get("relayed"),
        "rejected_frames": sum((result.get("rejected_frames") or {}).values()),
        **by_type,
        "bound_pct": bound_pct,
        "completion_of_bound_pct": (round(100.0 * result["completion_pct"] / bound_pct, 2)
                                    if bound_pct and isinstance(result.get("completion_pct"), (int, float)) else None),
        "policy": result.get("policy"),
        "time_to_90_pct_s": (result.get("time_to_pct_s") or {}).get("90"),
    }


def summarize(rows: list[dict]) -> list[dict]:
    """Per (robots, range_m): the number of runs, and the mean and the minimum (the maximum for ATE and
    iterations, where less is better) of the main figures over the seeds that produced them."""
    out = []
    key = lambda r: (r["robots"], r["range_m"])  # noqa: E731
    for (n, rng), group in itertools.groupby(sorted(rows, key=key), key=key):
        group = list(group)
        s = {"robots": n, "range_m": rng, "runs": len(group)}
        for col, worst in (("completion_pct", min), ("completion_of_bound_pct", min), ("iterations", max),
                           ("occupied_precision", min),
                           ("free_precision", min), ("worst_ate_rmse_m", max), ("radio_max_hops", max)):
            vals = [r[col] for r in group if isinstance(r[col], (int, float)) and math.isfinite(r[col])]
            s[f"{col}_mean"] = round(sum(vals) / len(vals), 4) if vals else None
            s[f"{col}_worst"] = worst(vals) if vals else None
        out.append(s)
    return out


def _valid_result(path: Path) -> bool:
    """A result.json that ``relaymap run`` judged valid (--resume keeps it; a failed run is run again)."""
    if not path.exists():
        return False
    outcome = json.loads(path.read_text()).get("outcome")
    return outcome is None or bool(outcome.get("ok"))


def _command(scenario: str, run: Run, out: Path, extra: list[str]) -> list[str]:
    return [sys.executable, "-m", "relaymap.cli", "run", "--scenario", scenario, "--robots", str(run.robots),
            "--range", f"{run.range_m:g}", "--seed", str(run.seed), "--out", str(out),
            "--port", str(free_port()), *extra]


def write_summary(path: Path, rows: list[dict]) -> None:
    """summary.csv: the header, then one row per run (relaymap/plots.py draws from it)."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=COLUMNS)
        w.writeheader()
        w.writerows(rows)


def sweep(scenario: str, runs: list[Run], out: Path, jobs: int = 1, extra: list[str] | None = None,
          resume: bool = False, print_fn=print, stream=None, bounds: dict | None = None) -> int:
    """Run ``runs`` (each ``relaymap run`` in ``out/<run.name>``), at most ``jobs`` at a time; write
    ``out/summary.csv``, print the per-configuration table of the valid runs and draw the plots in
    ``out/plots/``. With ``resume``, a run whose folder already holds a valid result.json is read, not
    run again. Progress goes to ``stream`` (default stdout): a bar over the runs on a terminal, else a
    line per run. ``bounds``: {(robots, range_m): reach bound %} for summary.csv. Returns 0 if every run
    gave a valid result, else 1."""
    bounds = dict(bounds or {})
    extra = list(extra or [])
    out.mkdir(parents=True, exist_ok=True)
    todo = [r for r in runs if not (resume and _valid_result(out / r.name / "result.json"))]
    results: dict[Run, dict] = {}  # every run that wrote its result.json, read once
    exit_codes: dict[Run, int] = {}
    for r in runs:
        if r not in todo:
            results[r] = json.loads((out / r.name / "result.json").read_text())
            print_fn(f"sweep: {r.name}: kept from an earlier sweep (--resume)")
    running: dict[Run, tuple[subprocess.Popen, object, float]] = {}
    failed: list[Run] = []
    interrupted = False

    def on_term(signum, frame):
        raise KeyboardInterrupt  # SIGTERM as Ctrl-C: the runs in progress are stopped, none is orphaned

    old_term = signal.signal(signal.SIGTERM, on_term)
    shown = SweepProgress(len(runs), kept=len(runs) - len(todo), stream=stream, print_fn=print_fn)
    try:
        while todo or running:
            while todo and len(running) < max(1, jobs):
                r = todo.pop(0)
                (out / r.name).mkdir(parents=True, exist_ok=True)
                (out / r.name / "result.json").unlink(missing_ok=True)  # an earlier sweep's, now run again
                log = open(out / r.name / "run.log", "w")
                p = subprocess.Popen(_command(scenario, r, out / r.name, extra), stdout=log, stderr=subprocess.STDOUT)
                running[r] = (p, log, time.monotonic())
            time.sleep(0.2)
            shown.tick()
            for r, (p, log, t0) in list(running.items()):
                if p.poll() is None:
                    continue
                log.close()
                del running[r]
                res = out / r.name / "result.json"
                exit_codes[r] = p.returncode
                if p.returncode != 0:
                    failed.append(r)
                    shown.run_done(f"{r.name}: failed (exit {p.returncode}); see {out / r.name / 'run.log'}")
                    if res.exists():  # a result, but not a valid one: kept in summary.csv, marked failed
                        results[r] = json.loads(res.read_text())
                    continue
                d = results[r] = json.loads(res.read_text())
                shown.run_done(f"{r.name}: completion {d['completion_pct']} % in {d['iterations']} iterations, "
                               f"map {(d.get('map_quality') or {}).get('occupied_precision')} "
                               f"({time.monotonic() - t0:.0f} s wall)")
    except KeyboardInterrupt:
        interrupted = True
        shown.write("sweep: interrupted; stopping the runs in progress, summarising the finished ones")
    finally:
        shown.close()
        for p, log, _ in running.values():  # interrupted: each run stops its own processes on SIGTERM
            if p.poll() is None:
                p.terminate()
        for p, log, _ in running.values():
            try:
                p.wait(timeout=30)
            except subprocess.TimeoutExpired:
                p.kill()
            log.close()
        signal.signal(signal.SIGTERM, old_term)
    rows = [row(r, results[r], exit_codes.get(r, 0), bounds.get((r.robots, r.range_m))) for r in runs if r in results]
    good = [x for x in rows if x["status"] == "ok"]
    write_summary(out / "summary.csv", rows)
    print_fn("")
    print_fn(f"sweep: {scenario}, {len(good)} of {len(runs)} runs valid; per team size and range, mean (worst) over "
             f"the valid runs' seeds:")
    for s in summarize(good):
        bound = bounds.get((s["robots"], s["range_m"]))
        of_bound = "" if bound is None else f" of a {bound:.1f} % bound ({s['completion_of_bound_pct_mean']} % of it)"
        print_fn(f"  {s['robots']} robots, {s['range_m']:g} m, {s['runs']} runs: completion "
                 f"{s['completion_pct_mean']} % ({s['completion_pct_worst']}){of_bound}, iterations {s['iterations_mean']} "
                 f"({s['iterations_worst']}), occupied precision {s['occupied_precision_mean']} "
                 f"({s['occupied_precision_worst']}), worst robot ATE {s['worst_ate_rmse_m_mean']} m "
                 f"({s['worst_ate_rmse_m_worst']}), max hops {s['radio_max_hops_worst']}")
    for r in failed:
        print_fn(f"sweep: FAILED {r.name}: {row(r, results[r], exit_codes[r])['problems'] if r in results else 'no result'}")
    from relaymap.plots import write_plots  # matplotlib, only now

    name = next((results[r].get("scenario") for r in runs if r in results), None)
    plotted = write_plots(out, scenario=name)
    print_fn(f"sweep: every run in {out}/<run>/, one row per run in {out / 'summary.csv'}, plots drawn from it: "
             f"{', '.join(str(p) for p in plotted)}")
    if interrupted:
        return 130
    return 0 if not failed and len(good) == len(runs) else 1
