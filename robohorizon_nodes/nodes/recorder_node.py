"""recorder_node: record a chosen set of topics to one MCAP file (ros2msg schemas, standard MCAP tools read it).

Parameters: ``topics`` (names, relative ones resolve in the node namespace; default the lock-step topics),
``output`` (file path; default ``runs/recordings/<UTC time>.mcap``; an existing file is never overwritten: a
restarted recorder writes ``<name>.1.mcap``), ``image_every_n`` (observations keep their four images only every
n-th step of an episode, 0 = never, 1 = always (default); the state, joints and flags of every step are kept),
``status_every_s`` (seconds between "written so far" log lines with each topic's count, only when a count moved;
default 5, 0 = none: a long recording shows that it is still receiving, and a caller can wait on it).
Topics are subscribed as soon as they appear in the graph, with their advertised type, and stored as the raw CDR
bytes that arrived (no re-encoding); the log says each time a topic's matched publishers change (a sample published
before the recorder has matched its publisher is not in the file). Observations that lose their images to
``image_every_n`` are the exception: ``data/mcap_recorder.ImageDecimator`` re-encodes those (exact CDR; rclpy's
serialize_message pads the buffer with bytes that strict CDR readers refuse).
SIGINT/SIGTERM finalise the file (summary + index) before the process exits.
"""

from __future__ import annotations

import sys
import time

from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node

from robohorizon_nodes import graph_names
from robohorizon_nodes.data.mcap_recorder import ImageDecimator, McapRecorder, fresh_path
from robohorizon_nodes.ros import qos
from robohorizon_nodes.ros.node_main import run_node
from robohorizon_nodes.ros.params import declare_node_parameters

DEFAULT_TOPICS = [graph_names.OBSERVATION_TOPIC, graph_names.ACTION_TOPIC, graph_names.REWARD_TOPIC]


class RecorderNode(Node):
    def __init__(self, **kwargs):
        super().__init__("recorder_node", namespace=kwargs.pop("namespace", graph_names.DEFAULT_NAMESPACE), **kwargs)
        p = declare_node_parameters(self, {"topics": DEFAULT_TOPICS, "output": "", "image_every_n": 1,
                                           "status_every_s": 5.0})
        topics = list(p["topics"])
        output = p["output"] or time.strftime("runs/recordings/%Y%m%dT%H%M%SZ.mcap", time.gmtime())
        self.image_every_n = int(p["image_every_n"])
        self.decimator = ImageDecimator(self.image_every_n)   # ValueError naming the parameter for a negative value
        self.wanted = {self.resolve_topic_name(t): t for t in topics}
        self.recorder = McapRecorder(fresh_path(output))
        self._subs = {}
        self.create_timer(0.2, self.discover)
        self._reported: dict[str, int] = {}
        if float(p["status_every_s"]) < 0:
            raise ValueError(f"status_every_s must be >= 0 (0 = no status lines), got {p['status_every_s']}")
        if float(p["status_every_s"]) > 0:
            self.create_timer(float(p["status_every_s"]), self.report)
        self.discover()
        self.get_logger().info(f"recording {sorted(self.wanted)} to {self.recorder.path}")

    def discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name in self.wanted and name not in self._subs and types:
                datatype = types[0]
                msg_class = _import_type(datatype)
                self.recorder.add_topic(name, datatype)
                thin = datatype == graph_names.OBSERVATION_TYPE and self.image_every_n != 1

                def write(data: bytes, topic: str = name, thin: bool = thin) -> None:
                    self.recorder.write(topic, self.decimator.apply(data) if thin else data, time.time_ns())
                def matched(info, topic: str = name) -> None:
                    self.get_logger().info(f"{topic}: {info.current_count} publisher(s) matched")
                self._subs[name] = self.create_subscription(
                    msg_class, name, write, qos.LOCKSTEP, raw=True,
                    event_callbacks=SubscriptionEventCallbacks(matched=matched))
                self.get_logger().info(f"recording {name} ({datatype})")

    def matched_publishers(self, topic: str) -> int:
        """Publishers this recorder's own subscription to ``topic`` has matched (0 before it subscribes).

        A publisher's subscription count turns before the subscriber's side does; a volatile sample sent in that
        gap never reaches the file, so "the recorder can hear X" is this count, not the publisher's."""
        sub = self._subs.get(self.resolve_topic_name(topic))
        return sub.get_publisher_count() if sub is not None else 0

    def report(self) -> None:
        counts = dict(self.recorder.counts)
        if counts != self._reported:
            self._reported = counts
            self.get_logger().info("written so far (" + ", ".join(f"{t}: {n}" for t, n in sorted(counts.items()))
                                   + ")")

    def activity(self) -> int:
        """Messages written so far: run_node spins after a stop until this holds still, so a recording keeps what
        had already arrived when it was stopped."""
        return sum(self.recorder.counts.values())

    def close(self) -> None:
        if not self.recorder.closed:
            self.recorder.close()
            counts = ", ".join(f"{t}: {n}" for t, n in sorted(self.recorder.counts.items())) or "nothing"
            self.get_logger().info(f"closed {self.recorder.path} ({counts})")


def _import_type(datatype: str):
    pkg, kind, name = datatype.split("/")
    module = __import__(f"{pkg}.{kind}", fromlist=[name])
    return getattr(module, name)


def main(argv=None) -> int:
    return run_node(RecorderNode, argv)


if __name__ == "__main__":
    sys.exit(main())
