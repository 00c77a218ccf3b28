"""SIGTERM ends a test session the way Ctrl-C does, so every fixture's teardown still runs.

Without this, SIGTERM to the pytest process ends it at once: the node processes, supervisord graphs and shared-memory
files a running test started (each in its own process group, so a group-wide SIGTERM does not reach them) stay
behind. Raising KeyboardInterrupt in the main thread unwinds the running test's ``finally`` blocks and lets pytest
finish the session, which tears down every fixture still set up. A second SIGTERM during that teardown is ignored,
so a clean-up in progress (each has its own SIGKILL deadline) is not cut short; SIGKILL still ends everything.
"""

from __future__ import annotations

import signal
import threading

_interrupted = False


def _on_sigterm(signum, frame):
    global _interrupted
    if _interrupted:
        return
    _interrupted = True
    raise KeyboardInterrupt("SIGTERM: stopping the test session, tearing down its fixtures")


def turn_sigterm_into_interrupt() -> bool:
    """Install the handler; only the main thread can, so elsewhere (a test importing this) it does nothing."""
    if threading.current_thread() is not threading.main_thread():
        return False
    signal.signal(signal.SIGTERM, _on_sigterm)
    return True
