"""Shared fixtures. Discovery is pinned to this host before anything can call rclpy.init()."""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.pop("ROBOHORIZON_NETWORK_DISCOVERY", None)
# Always a test domain, never the shell's: a graph a user (or a colleague) runs beside the tests, e.g. on the
# launch scripts' default 42, must not receive the tests' nodes (measured: a shell's ROS_DOMAIN_ID=77 kept by
# setdefault put a test session into a running 77 graph). tests/ros_harness.py: TEST_DOMAINS, slot_domains.
from tests.ros_harness import slot_domains  # noqa: E402

os.environ["ROS_DOMAIN_ID"] = str(slot_domains()[0])

import pytest  # noqa: E402

from tests.stop_signal import turn_sigterm_into_interrupt  # noqa: E402


def pytest_configure(config):
    turn_sigterm_into_interrupt()


@pytest.fixture
def ros():
    """A fresh ROS context with a test-unique domain id, an executor spun from the test thread, and teardown
    of every node added with ``ros.add(node)`` even when the test fails."""
    from tests.ros_harness import RosHarness

    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()


@pytest.fixture
def node_processes(tmp_path):
    """Start real node processes with ``start(script, *args)``; all are stopped (SIGKILL as a last resort)."""
    from tests.ros_harness import NodeProcess, unique_domain_id

    domain_id = unique_domain_id()
    started: list[NodeProcess] = []

    def start(script: str, *args: str, env=None) -> NodeProcess:
        proc = NodeProcess(script, *args, domain_id=domain_id, env=env,
                           log_path=tmp_path / f"{script}.{len(started)}.log")
        started.append(proc)
        return proc

    start.domain_id = domain_id
    try:
        yield start
    finally:
        for proc in reversed(started):
            proc.stop()
