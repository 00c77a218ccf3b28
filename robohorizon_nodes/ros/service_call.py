"""A service client that never waits forever (an rclpy client waits forever on a dead server,
ros2/rclpy#367): every call has a deadline, a failed or late call is retried after an exponential backoff
(``graph/backoff.py``), and a peer that is gone is logged once per outage, not once per retry.

    insert = DeadlineCall(node, InsertChunk, "/robohorizon/replay_node/insert", deadline_s=10.0)
    if insert.idle and insert.ready():     # nothing in flight and the backoff allows a try now
        insert.send(request)
    response = insert.poll()               # the response once it arrived, else None (a late one is abandoned)
    if response is not None and not response.ok: insert.fail("refused: ...")   # the caller's own verdict
    if response is not None and busy(response): insert.refused("rate limited")  # a peer asking to wait

Non-blocking by design: nodes call ``poll`` from a timer on the node's own executor (never
``spin_until_future_complete``, FINDINGS.md), so one executor can run a whole graph in a test.
"""

from __future__ import annotations

import time

from rclpy.node import Node

from robohorizon_nodes.graph.backoff import Backoff


class DeadlineCall:
    def __init__(self, node: Node, srv_type, name: str, deadline_s: float, backoff: Backoff | None = None):
        if deadline_s <= 0:
            raise ValueError(f"deadline_s must be > 0, got {deadline_s}")
        self.node, self.name, self.deadline_s = node, name, float(deadline_s)
        self.client = node.create_client(srv_type, name)
        self.backoff = backoff or Backoff()
        self._future = None
        self._sent_at = 0.0
        self.calls = self.timeouts = 0
        self._failures_before_reply = 0   # the backoff's count when the last reply arrived (refused() resumes it)
        self._refusing = False            # the last reply was refused(): its success is not an outage's end

    @property
    def idle(self) -> bool:
        return self._future is None

    def ready(self) -> bool:
        return self.backoff.ready(time.monotonic())

    def send(self, request) -> bool:
        """Start a call; False (and a backoff) when no server is there."""
        if not self.client.service_is_ready():
            self.fail("no server")
            return False
        self._future = self.client.call_async(request)
        self._sent_at = time.monotonic()
        self.calls += 1
        return True

    def poll(self):
        """The response if the call completed; None while in flight, or when it passed its deadline (abandoned)."""
        if self._future is None:
            return None
        if self._future.done():
            future, self._future = self._future, None
            if future.exception() is not None:
                self.fail(f"call raised {future.exception()!r}")
                return None
            self._failures_before_reply = self.backoff.failures
            if self.backoff.success() and not self._refusing:
                self.node.get_logger().info(f"{self.name}: answering again")
            self._refusing = False
            return future.result()
        if time.monotonic() - self._sent_at > self.deadline_s:
            self.client.remove_pending_request(self._future)
            self._future = None
            self.timeouts += 1
            self.fail(f"no answer within {self.deadline_s:.1f} s")
        return None

    def fail(self, why: str) -> None:
        """Count a failed attempt (also for a refusal the caller read in the response) and back off."""
        if self.backoff.failure(time.monotonic()):
            self.node.get_logger().warning(f"{self.name}: {why}; retrying with backoff (up to "
                                           f"{self.backoff.max_s:.0f} s), logged once until it answers")

    def refused(self, why: str) -> None:
        """The peer answered "not now" (e.g. a rate limiter): back off further than after the previous refusal
        (up to the backoff's max_s, so a waiting client does not resend at the initial delay), logged once per run
        of refusals."""
        first = self._failures_before_reply == 0
        self.backoff.failures = self._failures_before_reply
        self.backoff.failure(time.monotonic())
        self._refusing = True
        if first:
            self.node.get_logger().info(f"{self.name}: {why}; retrying with backoff (up to "
                                        f"{self.backoff.max_s:.0f} s) until it accepts, logged once")

    def cancel(self) -> None:
        if self._future is not None:
            self.client.remove_pending_request(self._future)
            self._future = None
