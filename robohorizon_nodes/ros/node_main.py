"""Start-up and shutdown shared by every node process.

``run_node(MyNode, argv)``: checks that discovery is pinned to this host (refusing with one clear line
otherwise), initialises rclpy, spins one SingleThreadedExecutor (``threads`` > 1: a MultiThreadedExecutor with that
many threads, for a node whose callback groups may run side by side, as replay_node's insert and sample), and on SIGINT/SIGTERM lets the node finish
(``drain``: a node with ``activity()`` first takes the messages already delivered; then ``node.close()`` if it has
one: flush files, finalise recordings) before destroying it and shutting down.
"""

from __future__ import annotations

import signal
import sys
import time
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
from rclpy.node import Node

from robohorizon_nodes.ros.discovery_guard import discovery_problem


def init_ros(args: list[str] | None = None, context=None) -> None:
    """``rclpy.init`` behind the localhost-discovery guard (raises SystemExit with the reason)."""
    problem = discovery_problem()
    if problem:
        raise SystemExit(problem)
    rclpy.init(args=args, context=context)


def drain(executor, node: Node, idle_spins: int = 3, max_s: float = 5.0) -> None:
    """After a stop signal, take what has already arrived before the node closes: a node with ``activity()`` (a
    count of what it has handled; the recorder's messages written) is spun until that count stays the same for
    ``idle_spins`` spins of 0.05 s, at most ``max_s``. Other nodes stop at once."""
    activity = getattr(node, "activity", None)
    if not callable(activity):
        return
    deadline, last, idle = time.monotonic() + max_s, activity(), 0
    while idle < idle_spins and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
        now = activity()
        idle = idle + 1 if now == last else 0
        last = now


def run_node(factory: Callable[..., Node], argv: list[str] | None = None, threads: int = 1) -> int:
    argv = list(sys.argv if argv is None else argv)
    problem = discovery_problem()
    if problem:
        print(problem, file=sys.stderr)
        return 2
    rclpy.init(args=argv)
    stopping = {"flag": False}

    def on_signal(signum, _frame):
        stopping["flag"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    node = None
    rc = 0
    try:
        node = factory()
        executor = SingleThreadedExecutor() if threads <= 1 else MultiThreadedExecutor(num_threads=threads)
        executor.add_node(node)
        while rclpy.ok() and not stopping["flag"]:
            executor.spin_once(timeout_sec=0.1)
        if rclpy.ok():
            drain(executor, node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception as exc:  # noqa: BLE001 - a node crash must still close files below
        print(f"{getattr(node, 'get_name', lambda: 'node')()}: fatal: {exc!r}", file=sys.stderr)
        rc = 1
        raise
    finally:
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return rc
