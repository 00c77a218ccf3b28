"""The one-cycle learning-rate shape shared by the BC baseline and the joint agent's actor.

    lr = one_cycle(peak=1e-3, total=2500, warmup_fraction=0.3, update=u)

A cosine rise from peak / 25 to peak over the warm-up, then a cosine fall to peak / 1e4 at ``total`` (torch's
OneCycleLR shape), written as a pure function of the update count so that a resumed run needs no scheduler state:
the count is in every checkpoint already.
"""

from __future__ import annotations

import math


def one_cycle(peak: float, total: int, warmup_fraction: float = 0.3, update: int = 0) -> float:
    """The learning rate of update ``update`` (0-based) of a ``total``-update cycle; past ``total`` it stays at its
    end value peak / 1e4 (callers that go on training switch to their own constant rate there). The warm-up share
    0.3 is torch's OneCycleLR default, which the BC probe used."""
    if total <= 0:
        raise ValueError(f"a one-cycle schedule needs total >= 1 updates, got {total}")
    if not 0.0 < warmup_fraction < 1.0:
        raise ValueError(f"warmup_fraction must be in (0, 1), got {warmup_fraction}")
    start, end = peak / 25.0, peak / 1e4
    up = max(1, int(warmup_fraction * total))
    if update < up:
        return start + (peak - start) * (1 - math.cos(math.pi * update / up)) / 2
    frac = min(1.0, (update - up) / max(1, total - up))
    return end + (peak - end) * (1 + math.cos(math.pi * frac)) / 2
