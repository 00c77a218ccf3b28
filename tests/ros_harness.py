"""Test harness for ROS 2 nodes: in-process (one context + executor per test) and real processes.

In-process: ``RosHarness`` owns a fresh ``rclpy.Context`` initialised with a test-unique domain id and a
SingleThreadedExecutor spun from the test thread (FINDINGS: ~1 ms per lock-step; ``spin_until_future_complete``
slows down when called repeatedly, so we poll ``spin_once``).

Processes: ``NodeProcess`` starts a launch script in its own process group, and ``stop()`` always ends that group
(SIGINT, then SIGTERM, then SIGKILL) and removes Fast DDS shared-memory files it left that no live process maps
or holds open.
"""

from __future__ import annotations

import fcntl
import itertools
import os
import re
import signal
import subprocess
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import rclpy
from rclpy.context import Context
from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

from tests.waiting import wait_until

ROOT = Path(__file__).resolve().parent.parent
_domain_counter = itertools.count()
# Domains the tests use: outside 0..100, where people run graphs (the launch scripts default to 42), and below 171
# so a graph that must run beside a test session has 171..232 (Fast DDS's last valid id) to itself.
TEST_DOMAINS = range(101, 171)
# Test runs side by side on one host (a fresh-clone CI run beside a developer's) each hold one slot, an flock on a
# file, and use only that slot's domains: spread by pid alone, two runs can share a domain, and then one run's
# service client is answered by the other run's node (a first insert answered "already staged").
SLOTS = 5
_slot: tuple[int, int] | None = None


def slot_domains() -> range:
    """This process's share of TEST_DOMAINS, claimed on first use and held until the process exits."""
    global _slot
    if _slot is None:
        lock_dir = Path(tempfile.gettempdir()) / "robohorizon-test-domains"
        lock_dir.mkdir(exist_ok=True)
        for k in range(SLOTS):
            fd = os.open(lock_dir / f"slot-{k}.lock", os.O_CREAT | os.O_RDWR, 0o666)   # not inherited by children
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            _slot = (k, fd)
            break
        else:
            raise RuntimeError(f"{SLOTS} test processes on this host already hold every slot of the test ROS domains "
                               f"({lock_dir}); wait for one to finish")
    width = len(TEST_DOMAINS) // SLOTS
    return TEST_DOMAINS[_slot[0] * width:(_slot[0] + 1) * width]


def unique_domain_id() -> int:
    """A domain id of this process's slot (slot_domains), cycling; its first is the process's default (conftest)."""
    domains = slot_domains()
    return domains[1 + next(_domain_counter) % (len(domains) - 1)]


class RosHarness:
    def __init__(self, domain_id: int | None = None, threads: int = 1):
        """threads > 1: a MultiThreadedExecutor (still spun from the test thread; its callbacks run on its pool), as
        run_node gives a node whose callback groups may run side by side."""
        self.domain_id = unique_domain_id() if domain_id is None else domain_id
        self.context = Context()
        rclpy.init(context=self.context, domain_id=self.domain_id)
        self.executor = (SingleThreadedExecutor(context=self.context) if threads <= 1
                         else MultiThreadedExecutor(num_threads=threads, context=self.context))
        self.nodes: list[Any] = []

    def add(self, node):
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, predicate: Callable[[], bool], timeout_s: float = 5.0, what: str = "condition") -> None:
        wait_until(predicate, timeout_s, what, between=lambda s: self.executor.spin_once(timeout_sec=s),
                   interval_s=0.01)

    def spin_for(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.01)

    def wait_for_message(self, node, msg_type, topic: str, timeout_s: float = 5.0,
                         predicate: Callable[[Any], bool] = lambda m: True, qos=10):
        """Subscribe ``topic`` on ``node`` and return the first message that satisfies ``predicate``."""
        got: list[Any] = []
        sub = node.create_subscription(msg_type, topic, lambda m: got.append(m) if predicate(m) else None, qos)
        try:
            self.spin_until(lambda: bool(got), timeout_s, f"a {msg_type.__name__} on {topic}")
            return got[0]
        finally:
            node.destroy_subscription(sub)

    def call(self, client, request, timeout_s: float = 5.0):
        """Call a service and return its response, spinning this executor meanwhile."""
        self.spin_until(lambda: client.service_is_ready(), timeout_s, f"service {client.srv_name}")
        future = client.call_async(request)
        self.spin_until(future.done, timeout_s, f"a response from {client.srv_name}")
        return future.result()

    def close(self) -> None:
        for node in reversed(self.nodes):
            close = getattr(node, "close", None)
            try:
                if callable(close):
                    close()
            finally:
                self.executor.remove_node(node)
                node.destroy_node()
        self.nodes.clear()
        self.executor.shutdown(timeout_sec=1.0)
        if self.context.ok():
            rclpy.shutdown(context=self.context)


# ---- real processes -----------------------------------------------------------------------------------------
def recorder_matched(log: str, topic: str) -> int:
    """The publishers a recorder_node process last said its subscription to ``topic`` matched (0 if it has not).

    Waiting on a publisher's subscription count is not enough across processes: the publisher's side turns first,
    and a volatile sample sent before the recorder's side has matched it never reaches the file."""
    counts = re.findall(rf"{re.escape(topic)}: (\d+) publisher\(s\) matched", log)
    return int(counts[-1]) if counts else 0


def recorder_written(log: str, topic: str) -> int:
    """The messages of ``topic`` a recorder_node process last said it had written (its ``status_every_s`` lines;
    0 before the first): a test stops the recorder once these reach what was sent, not after a fixed wait."""
    counts = re.findall(rf"written so far \([^)]*{re.escape(topic)}: (\d+)", log)
    return int(counts[-1]) if counts else 0


def _shm_files() -> set[str]:
    try:
        return {n for n in os.listdir("/dev/shm") if n.startswith(("fastrtps_", "fast_datasharing", "sem.fastrtps_"))}
    except FileNotFoundError:
        return set()


def _shm_files_in_use() -> set[str]:
    """Shm files some live process maps or holds open: Fast DDS keeps its ``*_el`` port lock files open (flock),
    never mapped. Deleting those of a live participant (this harness did, for files created while a test ran)
    lets the next participant take the live port for a zombie and reset it: a graph running beside the tests
    then lost every service reply to its restarted actors (measured 2026-12-15)."""
    used: set[str] = set()
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            with open(f"/proc/{pid}/maps") as f:
                for line in f:
                    if "/dev/shm/" in line:
                        used.add(line.rsplit("/dev/shm/", 1)[1].strip())
        except OSError:
            pass
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                target = os.readlink(f"/proc/{pid}/fd/{fd}")
                if target.startswith("/dev/shm/"):
                    used.add(target[len("/dev/shm/"):])
        except OSError:
            continue
    return used


def remove_stale_shm(before: set[str]) -> list[str]:
    """Remove Fast DDS shm files that appeared since ``before`` (a ``_shm_files()`` snapshot) and that no live
    process still maps or holds open; returns their names."""
    stale = sorted((_shm_files() - before) - _shm_files_in_use())
    for name in stale:
        try:
            os.unlink(f"/dev/shm/{name}")
        except OSError:
            pass
    return stale


class NodeProcess:
    """A node started through ``launch_scripts/<script>`` in its own process group."""

    def __init__(self, script: str, *args: str, domain_id: int, env: dict[str, str] | None = None,
                 log_path: Path | None = None):
        self.shm_before = _shm_files()
        full_env = dict(os.environ)
        full_env.update({"ROS_DOMAIN_ID": str(domain_id), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})
        full_env.update(env or {})
        self.log_path = log_path
        self._log = open(log_path, "wb") if log_path else subprocess.DEVNULL
        self.proc = subprocess.Popen(["bash", str(ROOT / "launch_scripts" / script), *args], env=full_env,
                                     stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True)

    @property
    def pid(self) -> int:
        return self.proc.pid

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log_text(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path and self.log_path.exists() else ""

    def stop(self, grace_s: float = 5.0) -> int | None:
        """SIGINT the group, then SIGTERM, then SIGKILL; return the exit code."""
        for sig, wait_s in ((signal.SIGINT, grace_s), (signal.SIGTERM, 2.0), (signal.SIGKILL, 2.0)):
            if self.proc.poll() is not None:
                break
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                break
            try:
                self.proc.wait(timeout=wait_s)
            except subprocess.TimeoutExpired:
                continue
        try:  # children that outlived the leader
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        if self._log is not subprocess.DEVNULL:
            self._log.close()
        self.clean_shm()
        return self.proc.returncode

    def clean_shm(self) -> list[str]:
        return remove_stale_shm(self.shm_before)
