"""Record already-serialised (CDR) ROS 2 messages to MCAP with ``ros2msg`` schemas, as rosbag2 does.

``McapRecorder(path)``: ``add_topic(topic, "sensor_msgs/msg/Image")`` once per topic, ``write(topic, cdr, t_ns)``
per message, ``close()`` to write the summary and index. Chunks are flushed as they fill, so a process killed
without ``close()`` still leaves every complete chunk readable (a non-seeking MCAP reader recovers them).
``fresh_path(path)`` never overwrites a recording (a restarted recorder writes ``name.1.mcap``, ``name.2.mcap``);
``keeps_images(step_id, every_n)`` is the image decimation a long run's recorder applies so its disk stays bounded;
``ImageDecimator`` applies it to raw observation CDR.

Why the decimator re-encodes with mcap-ros2-support and not with ``rclpy.serialization.serialize_message``: the
Fast DDS RMW's ``rmw_serialize`` (rmw_fastrtps_cpp, Jazzy) reports the *estimated* serialized size as the buffer's
length, not the bytes it wrote. For a MultiViewObservation with its 15 state names that is 8 bytes more than the CDR
it holds, and those bytes (like its alignment padding) are uninitialised heap memory. rclpy and mcap-ros2-support
read past them; a strict CDR reader (rosbags: at most 3 bytes of end padding, as the encapsulation options allow)
refuses the message. Messages published on the wire carry their exact length, so only re-serialised ones were hit.
"""

from __future__ import annotations

from pathlib import Path

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from robohorizon_nodes import graph_names
from robohorizon_nodes.data.episode import VIEW_NAMES
from robohorizon_nodes.data.ros2_schema import schema_text


def fresh_path(path: str | Path) -> Path:
    """``path`` if no file is there, else the first free ``stem.<k>.suffix`` (k = 1, 2, ...)."""
    path = Path(path)
    k = 0
    candidate = path
    while candidate.exists():
        k += 1
        candidate = path.with_name(f"{path.stem}.{k}{path.suffix}")
    return candidate


def keeps_images(step_id: int, every_n: int) -> bool:
    """Whether the observation at ``step_id`` (0 right after a reset) keeps its images: every ``every_n``-th step
    of each episode, its first included; ``every_n`` 1 keeps all, 0 none. The rest of the message is always kept."""
    if every_n < 0:
        raise ValueError(f"image_every_n must be >= 0 (0 = no images), got {every_n}")
    return every_n > 0 and step_id % every_n == 0


class ImageDecimator:
    """``apply(cdr)``: a raw ``MultiViewObservation`` (CDR bytes) as recorded under ``image_every_n``: unchanged on
    the steps that keep their images, else with the four images emptied (0 x 0, no data; every other field kept),
    re-encoded as exact CDR (module docstring). Costs ~1-2 ms a 64 px observation; no ROS import."""

    def __init__(self, every_n: int, datatype: str = graph_names.OBSERVATION_TYPE):
        keeps_images(0, every_n)   # ValueError naming image_every_n for a negative value
        self.every_n = every_n
        text = schema_text(datatype)
        self._decode = generate_dynamic(datatype, text)[datatype]
        self._encode = serialize_dynamic(datatype, text)[datatype]

    def apply(self, cdr: bytes) -> bytes:
        msg = self._decode(bytes(cdr))
        if keeps_images(msg.step_id, self.every_n):
            return cdr
        for view in VIEW_NAMES:   # the message has one Image field per view name
            image = getattr(msg, view)
            image.height = image.width = image.step = 0
            image.data = b""
        return self._encode(msg)


class McapRecorder:
    def __init__(self, path: str | Path, chunk_size: int = 1 << 20, compression: str = "zstd"):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")
        comp = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}[compression]
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=comp)
        self._writer.start(profile="ros2", library="robohorizon recorder")
        self._channels: dict[str, int] = {}
        self._schemas: dict[str, int] = {}
        self._sequence = 0
        self.counts: dict[str, int] = {}
        self.closed = False

    def add_topic(self, topic: str, datatype: str) -> None:
        if topic in self._channels:
            return
        if datatype not in self._schemas:
            self._schemas[datatype] = self._writer.register_schema(
                name=datatype, encoding=SchemaEncoding.ROS2, data=schema_text(datatype).encode())
        self._channels[topic] = self._writer.register_channel(
            topic=topic, message_encoding=MessageEncoding.CDR, schema_id=self._schemas[datatype])
        self.counts[topic] = 0

    def write(self, topic: str, cdr: bytes, log_time_ns: int, publish_time_ns: int | None = None) -> None:
        if self.closed:
            raise RuntimeError(f"recorder {self.path} is closed")
        self._writer.add_message(channel_id=self._channels[topic], log_time=log_time_ns, data=bytes(cdr),
                                 publish_time=log_time_ns if publish_time_ns is None else publish_time_ns,
                                 sequence=self._sequence)
        self._sequence += 1
        self.counts[topic] += 1

    def close(self) -> None:
        if self.closed:
            return
        self._writer.finish()
        self._file.close()
        self.closed = True
