"""Start-up and shutdown shared by every node process.

``run_node(MyNode, argv)``: checks that discovery is pinned to this host (refusing with one clear line
otherwise), initialises rclpy, spins one SingleThreadedExecutor (``threads`` > 1: a MultiThreadedExecutor with that
many threads, for a node whose callback groups may run side by side, as replay_node's insert and sample), and on SIGINT/SIGTERM lets the node finish
(``node.close()`` if it has one: flush files, finalise recordings) before destroying it and shutting down.
"""

from __future__ import annotations

import signal
import sys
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
