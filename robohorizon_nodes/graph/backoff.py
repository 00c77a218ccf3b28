"""Retry timing for every service call in the graph: exponential backoff with jitter, and a
"peer gone" flag so a node logs a dead peer once per outage, not once per retry.

    backoff = Backoff(initial_s=0.2, max_s=5.0)
    if backoff.ready(now):          # time for the next attempt?
        ...call...
    backoff.failure(now)            # -> True on the first failure of an outage (log it), False afterwards
    backoff.success()               # -> True when this ends an outage (log "back"), resets the delay

Delays: initial_s * factor**(k-1) after the k-th consecutive failure, capped at max_s, times a uniform factor in
[1 - jitter, 1] (our choice: jitter spreads N actors' retries after a replay restart instead of a thundering herd).
"""

from __future__ import annotations

import random


class Backoff:
    def __init__(self, initial_s: float = 0.2, max_s: float = 5.0, factor: float = 2.0, jitter: float = 0.25,
                 seed: int | None = None):
        if not 0 < initial_s <= max_s:
            raise ValueError(f"backoff: need 0 < initial_s <= max_s, got initial_s={initial_s}, max_s={max_s}")
        if factor < 1.0:
            raise ValueError(f"backoff: factor must be >= 1, got {factor}")
        if not 0.0 <= jitter < 1.0:
            raise ValueError(f"backoff: jitter must be in [0, 1), got {jitter}")
        self.initial_s, self.max_s, self.factor, self.jitter = float(initial_s), float(max_s), float(factor), jitter
        self._rng = random.Random(seed)
        self.failures = 0          # consecutive failures of the current outage (0 = healthy)
        self.total_failures = 0
        self._next_try = 0.0       # monotonic time of the next allowed attempt

    def delay_s(self) -> float:
        """The wait after the current number of consecutive failures (0 when healthy)."""
        if self.failures == 0:
            return 0.0
        base = min(self.max_s, self.initial_s * self.factor ** (self.failures - 1))
        return base * (1.0 - self.jitter * self._rng.random())

    def ready(self, now: float) -> bool:
        return now >= self._next_try

    def failure(self, now: float) -> bool:
        """Count a failed attempt at monotonic time ``now``; True if it starts an outage."""
        self.failures += 1
        self.total_failures += 1
        self._next_try = now + self.delay_s()
        return self.failures == 1

    def success(self) -> bool:
        """A successful attempt; True if it ends an outage."""
        ended = self.failures > 0
        self.failures = 0
        self._next_try = 0.0
        return ended
