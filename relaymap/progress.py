"""How ``relaymap run`` and ``relaymap sweep`` show their progress: a tqdm bar on a terminal, a plain line
per update otherwise (CI logs, a sweep's run.log).

The world reports its progress on stdout as one machine-readable line (world/server.py)::

    progress: t=120.0 iteration=3 coverage=45.2 wall=30.1 rtf=3.99 live=0,1,2 cap_t=900 cap_iterations=8

``parse`` reads it; ``RunProgress`` draws a run's bar over sim time (its total is the sim-time cap) and
``SweepProgress`` a sweep's bar over runs. tqdm is imported only when a bar is drawn.
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass

__all__ = ["PREFIX", "Progress", "parse", "is_terminal", "RunProgress", "SweepProgress", "duration"]

PREFIX = "progress: "
MAX_LINE = 1024  # a longer line is not a progress report (parsing stays bounded)


@dataclass(frozen=True)
class Progress:
    """One of the world's progress reports: sim time, iteration, coverage (%), wall time since the first
    tick, real-time factor, the nodes in the lockstep, and the run's caps (None when not known)."""
    t: float
    iteration: int
    coverage: float
    wall: float
    rtf: float
    live: tuple[int, ...]
    cap_t: float | None = None
    cap_iterations: int | None = None

    def plain(self) -> str:
        """The human line for logs."""
        cap = f" of {self.cap_t:.0f}" if self.cap_t else ""
        return (f"progress: iteration {self.iteration} | coverage {self.coverage:5.1f} % | sim {self.t:7.1f}{cap} s | "
                f"wall {self.wall:6.1f} s | rtf {self.rtf:5.2f}x | live {list(self.live)}")


_FIELDS = {"t": float, "iteration": int, "coverage": float, "wall": float, "rtf": float}


def parse(line: str) -> Progress | None:
    """The progress report in ``line``, or None if it is not one (any other line of the world's, a fault
    request, or a malformed report)."""
    if not line.startswith(PREFIX) or len(line) > MAX_LINE:
        return None
    fields = {}
    for item in line[len(PREFIX):].split():
        key, sep, value = item.partition("=")
        if not sep:
            return None
        fields[key] = value
    try:
        values = {k: conv(fields[k]) for k, conv in _FIELDS.items()}
        live = tuple(int(n) for n in fields.get("live", "").split(",") if n)
        cap_t = float(fields["cap_t"]) if "cap_t" in fields else None
        cap_it = int(fields["cap_iterations"]) if "cap_iterations" in fields else None
    except (KeyError, ValueError):
        return None
    return Progress(live=live, cap_t=cap_t, cap_iterations=cap_it, **values)


def is_terminal(stream) -> bool:
    """Whether ``stream`` is a terminal, where a bar redraws in place; anything else gets plain lines."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False


def duration(seconds: float) -> str:
    """``75`` -> "1 min 15 s"; for plain lines."""
    s = int(round(seconds))
    if s < 60:
        return f"{s} s"
    if s < 3600:
        return f"{s // 60} min {s % 60} s"
    return f"{s // 3600} h {s % 3600 // 60} min"


class _Bar:
    """A tqdm bar on ``stream`` when it is a terminal, else nothing: ``write`` then goes to ``print_fn``."""

    def __init__(self, stream, print_fn):
        self.stream = stream if stream is not None else sys.stdout
        self.print = print_fn
        self.terminal = is_terminal(self.stream)
        self.bar = None

    def _open(self, **kwargs):
        from tqdm import tqdm

        self.bar = tqdm(file=self.stream, dynamic_ncols=True, **kwargs)

    def write(self, line: str) -> None:
        """Any other line: above the bar on a terminal (the bar is redrawn under it), else printed."""
        if self.bar is not None:
            self.bar.write(line, file=self.stream)
        else:
            self.print(line)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class RunProgress(_Bar):
    """A run's progress from the world's reports: on a terminal a bar over sim time up to the cap, with
    iteration, coverage, real-time factor and live nodes; otherwise the plain line of each report."""

    def update(self, p: Progress) -> None:
        if not self.terminal:
            self.print(p.plain())
            return
        if self.bar is None:
            self._open(total=p.cap_t, unit="sim s", desc="run",
                       bar_format="{desc} {percentage:3.0f}%|{bar}| {n:.0f}/{total:.0f} sim s "
                                  "[{elapsed}<{remaining}{postfix}]" if p.cap_t else None)
        self.bar.n = min(p.t, p.cap_t) if p.cap_t else p.t
        self.bar.set_postfix_str(f"iteration {p.iteration}, coverage {p.coverage:.1f} %, rtf {p.rtf:.2f}x, "
                                 f"live {','.join(map(str, p.live))}", refresh=False)
        self.bar.refresh()


class SweepProgress(_Bar):
    """A sweep's progress over its runs: on a terminal a bar (runs done of all, time left); otherwise a
    "run k/N done" line per run. Runs kept from an earlier sweep count as done but not toward the rate."""

    def __init__(self, total: int, kept: int = 0, stream=None, print_fn=print, clock=time.monotonic):
        super().__init__(stream, print_fn)
        self.total, self.done, self.kept = total, kept, kept
        self.clock = clock
        self.t0 = self._drawn = clock()
        if self.terminal:
            self._open(total=total, initial=kept, unit="run", desc="sweep")

    def left_s(self) -> float | None:
        """Wall seconds left at the rate runs have finished so far (several at a time included), or None
        before the first has."""
        ran = self.done - self.kept
        if ran <= 0:
            return None
        return (self.clock() - self.t0) / ran * (self.total - self.done)

    def tick(self) -> None:
        """Redraw the bar (elapsed and time left move while the runs do), at most once a second."""
        if self.bar is not None and self.clock() - self._drawn >= 1.0:
            self._drawn = self.clock()
            self.bar.refresh()

    def run_done(self, message: str) -> None:
        """A run finished (or failed); ``message`` says how."""
        self.done += 1
        if self.bar is not None:
            self.bar.write(f"sweep: {message}", file=self.stream)
            self.bar.update(1)
            return
        left = self.left_s()
        eta = "" if left is None or self.done >= self.total else f"; about {duration(left)} left"
        self.print(f"sweep: run {self.done}/{self.total} done: {message}{eta}")
