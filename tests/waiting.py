"""Polling a condition against a deadline, for tests that watch real processes, their logs and files.

Deadlines are generous and the poll short, so a loaded machine only makes a test slower, never wrong; a process
that died ends the wait at once with what it said instead of running out the deadline.
"""

from __future__ import annotations

import time
from typing import Callable, Optional


def wait_until(predicate: Callable[[], object], timeout_s: float, what: str, *,
               between: Optional[Callable[[float], None]] = None, interval_s: float = 0.2,
               died: Optional[Callable[[], Optional[str]]] = None,
               details: Optional[Callable[[], str]] = None) -> None:
    """Return once ``predicate()`` is true; raise ``TimeoutError`` naming ``what`` after ``timeout_s``.

    ``between(interval_s)`` runs between polls instead of sleeping (e.g. spinning an executor, so subscriptions
    deliver while the test waits). ``died()`` returns a reason when the watched process is gone, which fails the
    wait with that reason; ``details()`` is appended to either failure (e.g. the process's log).
    """
    deadline = time.monotonic() + timeout_s
    while not predicate():
        extra = f"\n{details()}" if details is not None else ""
        reason = died() if died is not None else None
        if reason:
            raise AssertionError(f"{what}: {reason}{extra}")
        if time.monotonic() > deadline:
            raise TimeoutError(f"{what}: not within {timeout_s} s{extra}")
        if between is not None:
            between(interval_s)
        else:
            time.sleep(interval_s)
