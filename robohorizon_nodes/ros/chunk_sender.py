"""An actor's way of getting finished episodes into replay_node without losing any.

    sender = ChunkSender(node, ChunkSpool(dir, max_bytes, max_chunks), actor_id="pair0", chunk_steps=100,
                         deadline_s=10.0)
    sender.ship(episode, episode_id)   # sliced into chunks, each spooled to disk (fsync) before any is sent
    sender.pump()                      # from a timer: sends the oldest unacknowledged chunk, one at a time

A chunk leaves the spool only when the replay acknowledged it (after its own fsync) or when the spool is full
(oldest dropped, logged). A call that times out or finds no server is retried after a backoff. A refusal by the
replay's rate limiter (message "rate limited: ...") is back-pressure, not an error: the chunk stays, is retried
after the backoff for as long as it takes, and ``backpressure`` is True from then until the spool is empty (the
actor starts no new episode meanwhile: Reverb's blocking insert; releasing it at the first acknowledgement let an
actor start an episode per accepted chunk, and its spool grew by a chunk an episode -- measured, 27 chunks). The same
hold starts when ``pause_unacked_chunks`` chunks (0 = never) wait in the spool unacknowledged, whatever the reason
(the replay down, restarting or too slow): an actor that kept collecting while the replay was down filled its spool
to its cap (500 unacknowledged chunks after 8 replay kills, measured) with episodes of an ever staler policy, and
then dropped the oldest. Any other refusal (``ok = false``) is retried
``max_refusals`` times, then the chunk is dropped with the replay's reason -- a malformed chunk would never be
accepted. The spool holds serialized
``EpisodeChunk`` messages, so a restarted actor re-sends exactly the bytes it spooled.
"""

from __future__ import annotations

from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from robohorizon_msgs.msg import EpisodeChunk
from robohorizon_msgs.srv import InsertChunk
from robohorizon_nodes import graph_names
from robohorizon_nodes.graph.chunk_spool import ChunkSpool
from robohorizon_nodes.data.episode_recorder import chunk_slices
from robohorizon_nodes.ros.convert import episode_to_chunk
from robohorizon_nodes.ros.service_call import DeadlineCall


RATE_LIMITED = "rate limited"   # data/rate_limiter.py's reasons start so


class ChunkSender:
    def __init__(self, node: Node, spool: ChunkSpool, actor_id: str, chunk_steps: int, deadline_s: float,
                 max_refusals: int = 3, service: str = graph_names.REPLAY_INSERT, pause_unacked_chunks: int = 0):
        self.node, self.spool, self.actor_id, self.chunk_steps = node, spool, actor_id, int(chunk_steps)
        self.max_refusals, self.pause_unacked_chunks = int(max_refusals), int(pause_unacked_chunks)
        self.insert = DeadlineCall(node, InsertChunk, service, deadline_s)
        self._in_flight: str | None = None
        self._refusals: dict[str, int] = {}
        self.acked = self.refused = self.rate_limited = 0
        # the replay's rate limiter refused an insert, or pause_unacked_chunks chunks wait; cleared when the spool is
        # empty
        self.backpressure = False
        self.unacked_pauses = 0     # holds started by pause_unacked_chunks
        self.replay_episodes = self.replay_steps = 0   # what the replay reported with the last ack
        for problem in spool.problems:
            node.get_logger().warning(f"spool: {problem}")
        if len(spool):
            node.get_logger().info(f"spool: {len(spool)} chunks ({spool.bytes_used / 1e6:.1f} MB) from an earlier "
                                   f"run not yet acknowledged; re-sending them")
        self._hold_if_unacknowledged()

    def _hold_if_unacknowledged(self) -> None:
        if self.pause_unacked_chunks > 0 and len(self.spool) >= self.pause_unacked_chunks and not self.backpressure:
            self.backpressure = True
            self.unacked_pauses += 1
            self.node.get_logger().warning(
                f"{len(self.spool)} chunks unacknowledged (pause_unacked_chunks {self.pause_unacked_chunks}): "
                "pausing new episodes until the replay has taken them all")

    def ship(self, episode, episode_id: int) -> None:
        parts = chunk_slices(episode, self.chunk_steps)
        dropped = []
        for i, part in enumerate(parts):
            msg = episode_to_chunk(part, actor_id=self.actor_id, episode_id=episode_id, chunk_index=i,
                                   last_chunk=i == len(parts) - 1)
            dropped += self.spool.put(f"{self.actor_id}/{episode_id}/{i}", serialize_message(msg))
        if dropped:
            self.node.get_logger().warning(f"spool full ({len(self.spool)} chunks, {self.spool.bytes_used} bytes): "
                                           f"dropped the oldest unacknowledged chunks {dropped}")
        self._hold_if_unacknowledged()

    def pump(self) -> None:
        response = self.insert.poll()
        if response is not None:
            key, self._in_flight = self._in_flight, None
            if response.ok:
                self.spool.ack(key)
                self._refusals.pop(key, None)
                self.acked += 1
                self.backpressure = self.backpressure and len(self.spool) > 0  # held until the spool is drained
                self.replay_episodes, self.replay_steps = int(response.episodes), int(response.steps)
            elif response.message.startswith(RATE_LIMITED):
                self.rate_limited += 1
                self.backpressure = True
                self.insert.refused(f"replay rate limiting inserts ({response.message}); holding chunk {key} and "
                                    "pausing new episodes")
            else:
                self._refusals[key] = self._refusals.get(key, 0) + 1
                if self._refusals[key] >= self.max_refusals:
                    self.node.get_logger().error(f"replay refused chunk {key} {self.max_refusals} times "
                                                 f"({response.message}); dropped")
                    self.spool.ack(key)
                    self._refusals.pop(key)
                    self.refused += 1
                    self.backpressure = self.backpressure and len(self.spool) > 0
                else:
                    self.insert.fail(f"refused {key}: {response.message}")
        elif self.insert.idle:
            self._in_flight = None  # timed out: the same chunk goes again after the backoff
        if self.insert.idle and self.insert.ready() and len(self.spool):
            key = self.spool.pending()[0]
            msg = deserialize_message(self.spool.read(key), EpisodeChunk)
            if self.insert.send(InsertChunk.Request(chunk=msg)):
                self._in_flight = key

    def close(self) -> None:
        self.insert.cancel()
