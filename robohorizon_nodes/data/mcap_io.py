"""MCAP recording of episodes: the same topics and ``ros2msg`` schemas the graph publishes.

``write_episodes_mcap`` turns stored episodes into ``/robohorizon/observation`` (MultiViewObservation) and
``/robohorizon/action`` (Action) messages, one observation per step and one action per step but the last,
stamped at the control rate. Any standard MCAP tool can read the file; ``read_observations`` decodes it back with
``mcap-ros2-support``. No ROS import: messages are encoded from the fields of :mod:`robohorizon_nodes.data.codec`
(the layout the ROS conversion uses too) by mcap-ros2-support's dynamic encoder.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable, Iterator, Mapping

import numpy as np
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from mcap_ros2.writer import Writer as Ros2Writer

from robohorizon_nodes import graph_names
from robohorizon_nodes.data.codec import action_fields, decode_observation, episode_step_observation_fields
from robohorizon_nodes.data.episode import Episode
from robohorizon_nodes.data.ros2_schema import schema_text

OBSERVATION_TOPIC = graph_names.absolute(graph_names.OBSERVATION_TOPIC)
ACTION_TOPIC = graph_names.absolute(graph_names.ACTION_TOPIC)


def write_episodes_mcap(path: str | Path, episodes: Iterable[Episode],
                        camera_k: Mapping[str, np.ndarray] | None = None, *, control_hz: float = 10.0,
                        joint_names: list[str] | None = None, start_ns: int = 0) -> int:
    """Write ``episodes`` to ``path`` (written to ``path.tmp`` then renamed); returns the message count.

    Timestamps are synthetic and deterministic (``start_ns`` + step / ``control_hz``), so the same episodes give
    a byte-identical file.
    """
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp")
    dt_ns = int(round(1e9 / control_hz))
    count = 0
    ns = start_ns
    with open(tmp, "wb") as f:
        writer = Ros2Writer(f)
        obs_schema = writer.register_msgdef(graph_names.OBSERVATION_TYPE, schema_text(graph_names.OBSERVATION_TYPE))
        act_schema = writer.register_msgdef(graph_names.ACTION_TYPE, schema_text(graph_names.ACTION_TYPE))
        for episode_id, ep in enumerate(episodes):
            names = joint_names or [f"joint{i}" for i in range(ep.joint_pos.shape[1])]
            for t in range(len(ep)):
                obs = episode_step_observation_fields(ep, t, episode_id=episode_id, joint_names=names, stamp_ns=ns,
                                                      camera_k=camera_k)
                writer.write_message(OBSERVATION_TOPIC, obs_schema, obs, log_time=ns, publish_time=ns,
                                     sequence=count)
                count += 1
                if t < len(ep) - 1:
                    act = action_fields(ep.action[t], episode_id=episode_id, step_id=t, stamp_ns=ns)
                    writer.write_message(ACTION_TOPIC, act_schema, act, log_time=ns + 1, publish_time=ns + 1,
                                         sequence=count)
                    count += 1
                ns += dt_ns
        writer.finish()
    tmp.replace(path)
    return count


def read_messages(path: str | Path, topics: list[str] | None = None) -> Iterator[tuple[str, int, object]]:
    """Yield ``(topic, log_time_ns, decoded message)`` from an MCAP file with ros2msg schemas."""
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _schema, channel, message, decoded in reader.iter_decoded_messages(topics=topics):
            yield channel.topic, message.log_time, decoded


def read_observations(path: str | Path) -> Iterator[dict]:
    """Decoded observations as plain values (:func:`robohorizon_nodes.data.codec.decode_observation`: ``images``
    by view name, ``images_array`` (V, H, W, 3), ``joint_names``, ``joint_pos``, ``state`` ...)."""
    for _topic, _t, m in read_messages(path, [OBSERVATION_TOPIC]):
        yield decode_observation(m)
