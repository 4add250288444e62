"""Burst loss: a Gilbert-Elliott two-state Markov channel on every directed link.

Model (Gilbert 1960, "Capacity of a burst-noise channel"; Elliott 1963, "Estimates of error rates for
codes on burst-noise channels"): each directed link src -> dst is in a good or a bad state, and the state
is a Markov chain stepped once per tick. A reception is lost with probability ``loss_bad`` while its link
is bad and ``loss_good`` while it is good. The chain is given by what one can measure on a real link:

- ``bad_fraction`` pi_B, the long-run fraction of time the link is bad;
- ``mean_bad_s``, the mean length of a bad period in sim seconds.

With tick ``dt`` the per-tick transition probabilities follow: p(bad -> good) = r = dt / mean_bad_s (a
bad period lasts 1 / r ticks on average, geometrically distributed), and p(good -> bad) = p =
r * pi_B / (1 - pi_B), the value that makes pi_B = p / (p + r) the stationary bad fraction. So the mean
good period is mean_bad_s * (1 - pi_B) / pi_B, and the long-run loss is pi_B * loss_bad + (1 - pi_B) *
loss_good.

The chain is simulated exactly but lazily: the first state is drawn from the stationary distribution
at tick 0, and each good or bad period gets a geometric length in ticks (the sojourn time of the
per-tick chain), so a link costs nothing while no frame crosses it. Each directed link has two
generators seeded from (seed, src, dst): one for its state sequence, one for its loss draws. A link's
state at a tick is therefore a function of (seed, src, dst, tick) alone: it does not depend on other
links, on the order frames are processed in, or on how much traffic the link carried.
"""
from __future__ import annotations

import numpy as np

_TAG_STATE, _TAG_LOSS = 41, 42  # stream tags of the per-link generators


class _Chain:
    """One link's state sequence: bad or good, and the first tick of the next period."""

    __slots__ = ("rng", "bad", "since", "until")

    def __init__(self, rng: np.random.Generator, bad: bool, until: int):
        self.rng, self.bad, self.since, self.until = rng, bad, 0, until


class GilbertElliott:
    """Per-link good/bad Markov channels with the given bad fraction, mean bad period and loss rates."""

    def __init__(self, bad_fraction: float, mean_bad_s: float = 1.0, loss_bad: float = 0.8,
                 loss_good: float = 0.0, dt: float = 0.1, seed: int = 0):
        if not 0.0 <= bad_fraction < 1.0:
            raise ValueError(f"bad_fraction must be in [0, 1), got {bad_fraction}")
        if not 0.0 <= loss_bad <= 1.0 or not 0.0 <= loss_good <= 1.0:
            raise ValueError(f"loss probabilities must be in [0, 1], got loss_bad={loss_bad}, loss_good={loss_good}")
        self.bad_fraction = float(bad_fraction)
        self.mean_bad_s = float(mean_bad_s)
        self.loss_bad = float(loss_bad)
        self.loss_good = float(loss_good)
        self.dt = float(dt)
        self.seed = int(seed)
        self.p_good_bad, self.p_bad_good = transition_probs(bad_fraction, mean_bad_s, dt)
        self._chains: dict[tuple[int, int], _Chain] = {}
        self._loss_rng: dict[tuple[int, int], np.random.Generator] = {}

    def _period(self, rng: np.random.Generator, bad: bool) -> int:
        """Length in ticks of a period in state ``bad`` (geometric: the per-tick chain's sojourn time)."""
        p = self.p_bad_good if bad else self.p_good_bad
        if p <= 0.0:
            return 1 << 62  # never leaves (a good state when bad_fraction is 0)
        return int(rng.geometric(p))

    def bad(self, src: int, dst: int, tick: int) -> bool:
        """Whether link src -> dst is in the bad state at ``tick`` (ticks asked for must not go back)."""
        ch = self._chains.get((src, dst))
        if ch is None:
            rng = np.random.default_rng([self.seed, src, dst, _TAG_STATE])
            first = bool(rng.random() < self.bad_fraction)
            ch = self._chains[(src, dst)] = _Chain(rng, first, self._period(rng, first))
        if tick < ch.since:
            raise ValueError(f"link {src}->{dst}: tick {tick} is before the current period (from tick {ch.since})")
        while tick >= ch.until:
            ch.bad = not ch.bad
            ch.since = ch.until
            ch.until += self._period(ch.rng, ch.bad)
        return ch.bad

    def lost(self, src: int, dst: int, tick: int) -> bool:
        """Whether a reception on link src -> dst at ``tick`` is lost to the channel's state."""
        p = self.loss_bad if self.bad(src, dst, tick) else self.loss_good
        if p <= 0.0:
            return False
        rng = self._loss_rng.get((src, dst))
        if rng is None:
            rng = self._loss_rng[(src, dst)] = np.random.default_rng([self.seed, src, dst, _TAG_LOSS])
        return bool(rng.random() < p)


def transition_probs(bad_fraction: float, mean_bad_s: float, dt: float) -> tuple[float, float]:
    """(p(good -> bad), p(bad -> good)) per tick of ``dt`` for a chain that is bad ``bad_fraction`` of the
    time in periods of mean ``mean_bad_s``. Raises ValueError when no chain of that tick has them (a
    mean bad period shorter than a tick, or good periods that would have to be shorter than a tick)."""
    if not 0.0 <= bad_fraction < 1.0:
        raise ValueError(f"bad_fraction must be in [0, 1), got {bad_fraction}")
    if not mean_bad_s >= dt > 0:
        raise ValueError(f"mean_bad_s must be at least one tick ({dt} s), got {mean_bad_s}")
    r = dt / mean_bad_s
    p = r * bad_fraction / (1.0 - bad_fraction)
    if p > 1.0:
        raise ValueError(f"a bad fraction of {bad_fraction} with bad periods of {mean_bad_s} s needs good periods "
                         f"shorter than a tick ({dt} s)")
    return p, r
