"""recorder_node: record a chosen set of topics to one MCAP file (ros2msg schemas, standard MCAP tools read it).

Parameters: ``topics`` (names, relative ones resolve in the node namespace; default the lock-step topics),
``output`` (file path; default ``runs/recordings/<UTC time>.mcap``; an existing file is never overwritten: a
restarted recorder writes ``<name>.1.mcap``), ``image_every_n`` (observations keep their four images only every
n-th step of an episode, 0 = never, 1 = always (default); the state, joints and flags of every step are kept).
Topics are subscribed as soon as they appear in the graph, with their advertised type, and stored as the raw CDR
bytes that arrived (no re-encoding), except observations that lose their images to ``image_every_n``.
SIGINT/SIGTERM finalise the file (summary + index) before the process exits.
"""

from __future__ import annotations

import sys
import time

from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from robohorizon_nodes import graph_names
from robohorizon_nodes.data.episode import VIEW_NAMES
from robohorizon_nodes.data.mcap_recorder import McapRecorder, fresh_path, keeps_images
from robohorizon_nodes.ros import qos
from robohorizon_nodes.ros.node_main import run_node
from robohorizon_nodes.ros.params import declare_node_parameters

DEFAULT_TOPICS = [graph_names.OBSERVATION_TOPIC, graph_names.ACTION_TOPIC, graph_names.REWARD_TOPIC]


class RecorderNode(Node):
    def __init__(self, **kwargs):
        super().__init__("recorder_node", namespace=kwargs.pop("namespace", graph_names.DEFAULT_NAMESPACE), **kwargs)
        p = declare_node_parameters(self, {"topics": DEFAULT_TOPICS, "output": "", "image_every_n": 1})
        topics = list(p["topics"])
        output = p["output"] or time.strftime("runs/recordings/%Y%m%dT%H%M%SZ.mcap", time.gmtime())
        self.image_every_n = int(p["image_every_n"])
        keeps_images(0, self.image_every_n)   # ValueError naming the parameter for a negative value
        self.wanted = {self.resolve_topic_name(t): t for t in topics}
        self.recorder = McapRecorder(fresh_path(output))
        self._subs = {}
        self.create_timer(0.2, self.discover)
        self.discover()
        self.get_logger().info(f"recording {sorted(self.wanted)} to {self.recorder.path}")

    def discover(self) -> None:
        for name, types in self.get_topic_names_and_types():
            if name in self.wanted and name not in self._subs and types:
                datatype = types[0]
                msg_class = _import_type(datatype)
                self.recorder.add_topic(name, datatype)
                write = (self._observation_writer(name, msg_class)
                         if datatype == graph_names.OBSERVATION_TYPE and self.image_every_n != 1
                         else lambda data, topic=name: self.recorder.write(topic, data, time.time_ns()))
                self._subs[name] = self.create_subscription(msg_class, name, write, qos.LOCKSTEP, raw=True)
                self.get_logger().info(f"recording {name} ({datatype})")

    def _observation_writer(self, topic: str, msg_class):
        """Raw observations pass through on image steps; on the others the four images are emptied (one
        deserialise + serialise, ~49 KB a step at 64 px) so only every n-th step's pixels reach the disk."""
        def write(data: bytes) -> None:
            msg = deserialize_message(data, msg_class)
            if not keeps_images(msg.step_id, self.image_every_n):
                for view in VIEW_NAMES:   # the message has one Image field per view name
                    image = getattr(msg, view)
                    image.height = image.width = image.step = 0
                    image.data = b""
                data = serialize_message(msg)
            self.recorder.write(topic, data, time.time_ns())
        return write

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
