"""NumPy <-> ROS message conversion at the edge of every node.

The layout (views, encodings, field order) is :mod:`robohorizon_nodes.data.codec`'s, shared with MCAP writing;
this module only fills rclpy messages from the codec's fields and reads them back. Images go through
``tobytes()`` / ``np.frombuffer`` (never per-element copies); numeric sequences through ``array.array``. Every
conversion is exact on a round trip. Wrong shapes, dtypes or encodings raise ``ValueError`` naming the field, e.g.
``"front: expected uint8 (H, W, 3) for rgb8, got float32 (64, 64, 3)"``.
"""

from __future__ import annotations

import functools
import importlib
from typing import Any, Mapping

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import CameraInfo, Image

from robohorizon_msgs.msg import Action, EpisodeChunk, MultiViewObservation
from robohorizon_nodes.data import codec
from robohorizon_nodes.data.episode import Episode

IMAGE_ENCODINGS = codec.IMAGE_ENCODINGS


@functools.lru_cache(maxsize=None)
def _element_class(msg_class: type, field: str) -> type:
    """The message class of a ``sequence<pkg/Type>`` field, e.g. CameraInfo for ``camera_info``."""
    kind = msg_class.get_fields_and_field_types()[field]
    inner = kind[len("sequence<"):-1].split(",")[0] if kind.startswith("sequence<") else kind
    pkg, name = inner.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def fill_message(msg: Any, fields: Mapping[str, Any]) -> Any:
    """Set ``msg``'s fields from the codec's nested dict (sub-messages from dicts, lists of dicts as sequences of
    messages) and return it."""
    for name, value in fields.items():
        if isinstance(value, Mapping):
            fill_message(getattr(msg, name), value)
        elif isinstance(value, list) and value and isinstance(value[0], Mapping):
            cls = _element_class(type(msg), name)
            setattr(msg, name, [fill_message(cls(), v) for v in value])
        else:
            setattr(msg, name, value)
    return msg


def stamp_from_ns(ns: int) -> Time:
    return Time(**codec.stamp_fields(ns))


def image_to_msg(image: np.ndarray, encoding: str = "rgb8", field: str = "image", frame_id: str = "") -> Image:
    return fill_message(Image(), codec.image_fields(image, encoding, field=field, frame_id=frame_id))


def msg_to_image(msg: Image, field: str = "image") -> np.ndarray:
    return codec.decode_image(msg, field)


def camera_info_for(k: np.ndarray, resolution: int, frame_id: str) -> CameraInfo:
    return fill_message(CameraInfo(), codec.camera_info_fields(k, resolution, frame_id))


def observation_to_msg(**kwargs) -> MultiViewObservation:
    """A :class:`MultiViewObservation` from :func:`robohorizon_nodes.data.codec.observation_fields`'s arguments
    (``images`` maps each of VIEW_NAMES to (H, W, 3) uint8, ``joint_names``, ``joint_pos``, ``state`` ...)."""
    return fill_message(MultiViewObservation(), codec.observation_fields(**kwargs))


def msg_to_observation(msg: MultiViewObservation) -> dict:
    """Inverse of :func:`observation_to_msg` (images stacked in VIEW_NAMES order as ``images_array``)."""
    return codec.decode_observation(msg)


def action_to_msg(action: np.ndarray, *, episode_id: int, step_id: int, yaw_delta_rad: float = 0.0) -> Action:
    """``action`` = (dx_m, dy_m, dz_m, gripper) with gripper >= 0.5 meaning open."""
    return fill_message(Action(), codec.action_fields(action, episode_id=episode_id, step_id=step_id,
                                                      yaw_delta_rad=yaw_delta_rad))


def msg_to_action(msg: Action) -> np.ndarray:
    return codec.decode_action(msg)


def episode_to_chunk(ep: Episode, *, actor_id: str, episode_id: int, chunk_index: int = 0,
                     last_chunk: bool = True, demo: bool = False) -> EpisodeChunk:
    """A whole :class:`Episode` as one :class:`EpisodeChunk` (actor -> replay); :func:`chunk_to_episode` gives back
    an equal Episode, every field (seed, description and meta included) bit for bit."""
    return fill_message(EpisodeChunk(), codec.episode_chunk_fields(
        ep, actor_id=actor_id, episode_id=episode_id, chunk_index=chunk_index, last_chunk=last_chunk, demo=demo))


def chunk_to_episode(msg: EpisodeChunk, max_bytes: int | None = None) -> Episode:
    """``max_bytes``: refuse (ValueError) a chunk carrying more, strings included (codec.episode_chunk_nbytes)."""
    return codec.decode_episode_chunk(msg, max_bytes=max_bytes)
