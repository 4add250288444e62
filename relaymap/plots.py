"""A sweep's plots, drawn from its summary.csv (and, for the time series, each valid run's result.json).

- ``completion_vs_range.png``: per team size, the mean completion over the valid runs' seeds against radio
  range, with the minimum and maximum as error bars; the thesis's published value (Tables 4.1 and 4.2,
  relaymap/thesis.py) as a star where the thesis has the cell; the reach bound as a dashed line when
  summary.csv has a ``bound_pct`` column; failed runs as grey crosses, outside the means.
- ``completion_vs_time.png``: per valid run, completion against sim time at the end of every iteration
  (result.json ``iteration_log`` gives the time, ``completion_per_iteration`` the completion), from 0 at
  the start to the final map's ``completion_pct`` at the end of the run.
- ``radio_by_type.png``: per team size and range, the mean radio bytes of a valid run by message type
  (summary.csv ``bytes_<type>``), stacked.

matplotlib is imported here only, and drawn with its Agg canvas (no display, no pyplot state).
"""
from __future__ import annotations

import csv
import json
import math
from pathlib import Path

from relaymap.sweep import MESSAGE_TYPES, Run
from relaymap.thesis import published

__all__ = ["NAMES", "read_summary", "completion_series", "completion_vs_range", "completion_vs_time",
           "radio_by_type", "figures", "write_plots"]

NAMES = ("completion_vs_range", "completion_vs_time", "radio_by_type")
BYTE_COLUMNS = [f"bytes_{t}" for t in MESSAGE_TYPES] + ["bytes_other"]
_TEXT = {"status", "problems", "end_reason"}


def _number(text: str) -> float | None:
    try:
        v = float(text)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def read_summary(path: Path) -> list[dict]:
    """summary.csv's rows, with ``robots`` and ``seed`` as int and every other figure as float (None when
    the run has none)."""
    rows = []
    with open(path, newline="") as f:
        for raw in csv.DictReader(f):
            r = {k: (v if k in _TEXT else _number(v)) for k, v in raw.items()}
            r["robots"], r["seed"] = int(r["robots"]), int(r["seed"])
            rows.append(r)
    return rows


def _team(n: int) -> str:
    return f"{n} robot" if n == 1 else f"{n} robots"


def _valid(rows: list[dict]) -> list[dict]:
    return [r for r in rows if r.get("status") == "ok"]


def _mean(values: list[float]) -> float:
    return sum(values) / len(values)


def completion_series(result: dict) -> tuple[list[float], list[float]]:
    """(sim times, completion %) of one run: 0 at the start, the merged map at the end of each iteration
    (the time of the iteration's end in ``iteration_log``, its completion in ``completion_per_iteration``),
    and the final map at the run's end."""
    per_iteration = result.get("completion_per_iteration") or []
    ends = {}  # iteration -> sim time it ended (the last entry, should a restarted central repeat one)
    for entry in result.get("iteration_log") or []:
        if entry.get("frontiers") == -1:
            ends[entry["iteration"]] = entry["t"]
    ts, cs = [0.0], [0.0]
    for it in sorted(ends):
        if 1 <= it <= len(per_iteration):
            ts.append(float(ends[it]))
            cs.append(float(per_iteration[it - 1]))
    if result.get("sim_time_s") is not None and result.get("completion_pct") is not None:
        ts.append(float(result["sim_time_s"]))
        cs.append(float(result["completion_pct"]))
    return ts, cs


def _figure(title: str):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 5), layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    return fig, ax


def _no_runs(ax) -> None:
    ax.text(0.5, 0.5, "no valid runs", transform=ax.transAxes, ha="center", va="center")


def completion_vs_range(rows: list[dict], scenario: str | None = None):
    """The figure of completion against range, one colour per team size. Its artists carry gids for
    what they draw: ``mean_n{robots}`` (the means), ``thesis_n{robots}``, ``bound_n{robots}``, ``failed``."""
    fig, ax = _figure(f"{scenario or 'sweep'}: completion against radio range (valid runs: mean, min to max)")
    valid = _valid(rows)
    has_bound = any(r.get("bound_pct") is not None for r in rows)
    for i, n in enumerate(sorted({r["robots"] for r in rows})):
        colour = f"C{i % 10}"
        cells: dict[float, list[float]] = {}
        for r in valid:
            if r["robots"] == n and r["completion_pct"] is not None:
                cells.setdefault(r["range_m"], []).append(r["completion_pct"])
        ranges = sorted(cells)
        if ranges:
            means = [_mean(cells[x]) for x in ranges]
            below = [m - min(cells[x]) for m, x in zip(means, ranges)]
            above = [max(cells[x]) - m for m, x in zip(means, ranges)]
            bars = ax.errorbar(ranges, means, yerr=[below, above], fmt="-o", color=colour, capsize=4,
                               label=_team(n))
            bars.lines[0].set_gid(f"mean_n{n}")
        thesis = published(scenario, n)
        if thesis:
            (line,) = ax.plot([x for x, _, _ in thesis], [c for _, _, c in thesis], linestyle="none", marker="*",
                              markersize=11, color=colour, markerfacecolor="none", label=f"{_team(n)}: thesis")
            line.set_gid(f"thesis_n{n}")
        if has_bound:
            bound: dict[float, list[float]] = {}
            for r in valid:
                if r["robots"] == n and r.get("bound_pct") is not None:
                    bound.setdefault(r["range_m"], []).append(r["bound_pct"])
            if bound:
                (line,) = ax.plot(sorted(bound), [_mean(bound[x]) for x in sorted(bound)], linestyle="--",
                                  color=colour, label=f"{_team(n)}: bound")
                line.set_gid(f"bound_n{n}")
    failed = [r for r in rows if r.get("status") != "ok" and r.get("completion_pct") is not None]
    if failed:
        (line,) = ax.plot([r["range_m"] for r in failed], [r["completion_pct"] for r in failed], linestyle="none",
                          marker="x", color="grey", label="failed runs (not in the means)")
        line.set_gid("failed")
    if not valid:
        _no_runs(ax)
    ax.set_xlabel("radio range (m)")
    ax.set_ylabel("completion (%)")
    ax.set_ylim(0, 105)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small")
    return fig


def completion_vs_time(rows: list[dict], sweep_dir: Path):
    """The figure of completion against sim time, a line per valid run (gid: its folder's name), one
    colour per team size and range."""
    fig, ax = _figure("completion against sim time (valid runs; a point at the end of each iteration)")
    cells = sorted({(r["robots"], r["range_m"]) for r in _valid(rows)})
    labelled = set()
    for r in _valid(rows):
        run = Run(r["robots"], r["range_m"], r["seed"])
        path = Path(sweep_dir) / run.name / "result.json"
        if not path.exists():
            continue
        ts, cs = completion_series(json.loads(path.read_text()))
        cell = (run.robots, run.range_m)
        (line,) = ax.plot(ts, cs, "-o", markersize=3, color=f"C{cells.index(cell) % 10}",
                          label=None if cell in labelled else f"{_team(run.robots)}, {run.range_m:g} m")
        line.set_gid(run.name)
        labelled.add(cell)
    if not labelled:
        _no_runs(ax)
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel("completion (%)")
    ax.set_ylim(0, 105)
    if labelled:
        ax.legend(fontsize="small")
    return fig


def radio_by_type(rows: list[dict]):
    """The figure of radio traffic: per team size and range a bar of the mean kB a valid run sent, stacked
    by message type (each type's bars are a container labelled with the type)."""
    fig, ax = _figure("radio traffic by message type (mean of the valid runs)")
    valid = _valid(rows)
    cells = sorted({(r["robots"], r["range_m"]) for r in valid})
    x = list(range(len(cells)))
    bottom = [0.0] * len(cells)
    for j, col in enumerate(BYTE_COLUMNS):
        kb = []
        for cell in cells:
            vals = [r[col] for r in valid if (r["robots"], r["range_m"]) == cell and r.get(col) is not None]
            kb.append(_mean(vals) / 1000 if vals else 0.0)
        if not any(kb):
            continue  # a type nobody sent
        ax.bar(x, kb, bottom=bottom, color=f"C{j % 10}", label=col[len("bytes_"):])
        bottom = [b + k for b, k in zip(bottom, kb)]
    if not cells:
        _no_runs(ax)
    ax.set_xticks(x, [f"{_team(n)}\n{rng:g} m" for n, rng in cells])
    ax.set_ylabel("radio kB sent per run (every hop counts)")
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize="small")
    return fig


def _scenario_of(rows: list[dict], sweep_dir: Path) -> str | None:
    """The scenario's name, from the first run's result.json there is (summary.csv does not hold it)."""
    for r in rows:
        path = Path(sweep_dir) / Run(r["robots"], r["range_m"], r["seed"]).name / "result.json"
        if path.exists():
            return json.loads(path.read_text()).get("scenario")
    return None


def figures(sweep_dir: Path, scenario: str | None = None) -> dict:
    """name -> figure, for every plot of the sweep in ``sweep_dir``, drawn from its summary.csv."""
    rows = read_summary(Path(sweep_dir) / "summary.csv")
    scenario = scenario or _scenario_of(rows, sweep_dir)
    return {"completion_vs_range": completion_vs_range(rows, scenario),
            "completion_vs_time": completion_vs_time(rows, sweep_dir),
            "radio_by_type": radio_by_type(rows)}


def write_plots(sweep_dir: Path, scenario: str | None = None) -> list[Path]:
    """Draw every plot of the sweep in ``sweep_dir`` into ``sweep_dir/plots/<name>.png``; their paths."""
    folder = Path(sweep_dir) / "plots"
    folder.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures(sweep_dir, scenario).items():
        fig.savefig(folder / f"{name}.png", dpi=110)
        paths.append(folder / f"{name}.png")
    return paths
