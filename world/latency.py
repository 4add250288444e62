"""Per-hop latency with jitter: how many ticks after its transmission a reception arrives.

Model: each reception (one frame on one directed link src -> dst) takes a delay drawn uniformly from
[latency_s - jitter_s, latency_s + jitter_s] (jitter_s <= latency_s, so no delay is negative), the
"latency + jitter" of the ns-3 style realistic radio (docs/experiments.md, "Radio impairments"; REFERENCE
"Realistic loss": 2 to 10 ms per hop). The delay is quantised up to whole ticks, never below one: a frame
sent in tick k arrives in the radio input of tick k + max(1, ceil(delay / dt)), so a frame never arrives
before its delay has passed and a zero latency is the lockstep's own one-tick delivery. The medium keeps
the frames of one link in order (a later frame never overtakes an earlier one, world/radio.py), so the
delay a reception sees may be longer than its draw.

Each directed link draws from its own generator, seeded from (seed, src, dst): a link's delays do not
depend on other links' traffic or on the order links are processed in.
"""
from __future__ import annotations

import math

import numpy as np

_TAG = 31  # stream tag: this model's per-link generators differ from other models' for the same link


class Latency:
    """Uniform per-reception delay ``latency_s`` +/- ``jitter_s`` (sim s), quantised up to ticks of ``dt``."""

    def __init__(self, latency_s: float, jitter_s: float = 0.0, dt: float = 0.1, seed: int = 0):
        if not (latency_s >= 0 and 0 <= jitter_s <= latency_s and dt > 0):
            raise ValueError(f"latency needs 0 <= jitter_s <= latency_s and dt > 0, got latency_s={latency_s}, "
                             f"jitter_s={jitter_s}, dt={dt}")
        self.latency_s = float(latency_s)
        self.jitter_s = float(jitter_s)
        self.dt = float(dt)
        self.seed = int(seed)
        self._rng: dict[tuple[int, int], np.random.Generator] = {}

    def draw_s(self, src: int, dst: int) -> float:
        """One reception's delay on link src -> dst, in sim seconds, before quantisation."""
        if self.jitter_s == 0.0:
            return self.latency_s
        rng = self._rng.get((src, dst))
        if rng is None:
            rng = self._rng[(src, dst)] = np.random.default_rng([self.seed, src, dst, _TAG])
        return self.latency_s + self.jitter_s * (2.0 * rng.random() - 1.0)

    def ticks(self, delay_s: float) -> int:
        """A delay in whole ticks: the first tick boundary at or after it, at least one tick."""
        return max(1, math.ceil(delay_s / self.dt - 1e-9))

    def delay_ticks(self, src: int, dst: int) -> int:
        """One reception's delay on link src -> dst in ticks (1 = the next tick's radio input)."""
        return self.ticks(self.draw_s(src, dst))
