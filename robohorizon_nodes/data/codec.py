"""The wire layout of observations, actions and episode chunks, written once, without ROS.

Encoders return nested dicts whose keys are the fields of ``robohorizon_msgs`` messages (images as ``bytes``,
float sequences as ``array.array``); ``ros/convert.py`` fills ROS messages from them and ``data/mcap_io.py`` hands
them to mcap-ros2-support's dynamic encoder, so both carry the same bytes. Decoders read any object with the
message's attributes: an rclpy message or an MCAP-decoded one. Every conversion is exact on a round trip; wrong
shapes, dtypes or encodings raise ``ValueError`` naming the field, e.g.
``"front: expected uint8 (H, W, 3) for rgb8, got float32 (64, 64, 3)"``.

Observation layout: one ``sensor_msgs/Image`` per view of ``VIEW_NAMES`` (rgb8, frame_id = the view name), the
header in frame ``world``, optional ``camera_info`` (one per view, plumb_bob, no distortion, P = [K | 0]), the joint
state as float64, the task state as ``state_names`` / ``state_values``.

EpisodeChunk: arrays flattened row-major (float32, stages int16); ``seed`` and ``description`` in their own fields,
``meta`` as JSON in ``meta_json``, so a chunk round trip keeps every Episode field.

Integer fields are range-checked against their ROS type before a message is built (:func:`int_field`): rclpy
stores an out-of-range int without a word (Jazzy's generated setters check only under ``ROS_PYTHON_CHECK_FIELDS``)
and the wire value wraps, so ``chunk_index = 2**32`` would arrive as chunk 0 of the same episode.
Decoding a chunk bounds what a sender controls: ``meta_json`` nested deeper than ``META_MAX_DEPTH``, names longer
than ``MAX_NAME_CHARS`` and requests over a byte cap (:func:`episode_chunk_nbytes`, strings included) are refused
with ``ValueError``.
"""

from __future__ import annotations

import array
import json
from typing import Any, Mapping, Sequence

import numpy as np

from robohorizon_nodes.data.action_space import ACTION_DIM
from robohorizon_nodes.data.episode import VIEW_NAMES, Episode

WORLD_FRAME = "world"
OBSERVATION_ENCODING = "rgb8"

# encoding -> (dtype, channels); channels 0 means a 2-D image
IMAGE_ENCODINGS: dict[str, tuple[np.dtype, int]] = {
    "rgb8": (np.dtype(np.uint8), 3),
    "bgr8": (np.dtype(np.uint8), 3),
    "rgba8": (np.dtype(np.uint8), 4),
    "mono8": (np.dtype(np.uint8), 0),
    "mono16": (np.dtype(np.uint16), 0),
    "16UC1": (np.dtype(np.uint16), 0),
    "32FC1": (np.dtype(np.float32), 0),
}

# The ROS integer types the messages use, as (min, max) inclusive.
INT_RANGES: dict[str, tuple[int, int]] = {
    "int16": (-2**15, 2**15 - 1), "int32": (-2**31, 2**31 - 1), "int64": (-2**63, 2**63 - 1),
    "uint32": (0, 2**32 - 1), "uint64": (0, 2**64 - 1),
}
# Our choice: Episode.meta is provenance (a few levels: reward_labels -> program -> ...); json's C decoder
# recurses per level, so a 100,000-deep array raises RecursionError, and a few hundred levels still cost the
# hashing and staging code below a deep Python stack.
META_MAX_DEPTH = 32
# Our choice: names (actor_id, task, view and state names) are identifiers; actor_id and task end up in the replay's
# manifest, rewritten on every insert, so a megabyte name would cost every later insert.
MAX_NAME_CHARS = 256


# ---- primitives -------------------------------------------------------------------------------------------------
def int_field(value: Any, ros_type: str, field: str) -> int:
    """``value`` as an int within ROS type ``ros_type``'s range, else ValueError naming ``field``."""
    try:
        number = int(value)
    except (TypeError, ValueError, OverflowError):
        number = None
    if number is None or number != value:
        raise ValueError(f"{field}: expected an integer ({ros_type}), got {type(value).__name__} {value!r}")
    lo, hi = INT_RANGES[ros_type]
    if not lo <= number <= hi:
        raise ValueError(f"{field}: {number} is outside {ros_type} [{lo}, {hi}]")
    return number


def stamp_fields(ns: int) -> dict:
    return {"sec": int_field(int(ns // 1_000_000_000), "int32", "header.stamp.sec"),
            "nanosec": int(ns % 1_000_000_000)}


def stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def float_sequence(values, typecode: str, field: str) -> array.array:
    """``values`` as ``array.array`` of little-endian float32 (``"f"``) or float64 (``"d"``), flattened."""
    arr = np.asarray(values)
    if not np.issubdtype(arr.dtype, np.number) and arr.dtype != np.bool_:
        raise ValueError(f"{field}: expected numbers, got dtype {arr.dtype}")
    out = array.array(typecode)
    out.frombytes(np.ascontiguousarray(arr, dtype="<f4" if typecode == "f" else "<f8").ravel().tobytes())
    return out


def as_array(values, dtype) -> np.ndarray:
    """A read-only view of a message sequence (array.array / bytes share their buffer; lists are copied)."""
    if isinstance(values, (array.array, bytes, bytearray, memoryview)):
        return np.frombuffer(values, dtype=dtype)
    return np.asarray(values, dtype=dtype)


def _shape_text(channels: int) -> str:
    return "(H, W)" if channels == 0 else f"(H, W, {channels})"


# ---- images -----------------------------------------------------------------------------------------------------
def image_fields(image: np.ndarray, encoding: str = OBSERVATION_ENCODING, field: str = "image",
                 frame_id: str = "", stamp: int = 0) -> dict:
    """A ``sensor_msgs/Image`` as fields; ``image`` (H, W[, C]) of the encoding's dtype."""
    if encoding not in IMAGE_ENCODINGS:
        raise ValueError(f"{field}: unsupported encoding {encoding!r}; supported: {sorted(IMAGE_ENCODINGS)}")
    dtype, channels = IMAGE_ENCODINGS[encoding]
    if not isinstance(image, np.ndarray):
        raise ValueError(f"{field}: expected a numpy array, got {type(image).__name__}")
    want_ndim = 2 if channels == 0 else 3
    if image.dtype != dtype or image.ndim != want_ndim or (channels and image.shape[2] != channels):
        raise ValueError(f"{field}: expected {dtype} {_shape_text(channels)} for {encoding}, "
                         f"got {image.dtype} {image.shape}")
    return {"header": {"stamp": stamp_fields(stamp), "frame_id": frame_id},
            "height": int_field(image.shape[0], "uint32", f"{field}.height"),
            "width": int_field(image.shape[1], "uint32", f"{field}.width"), "encoding": encoding, "is_bigendian": 0,
            "step": int_field(image.shape[1] * max(channels, 1) * dtype.itemsize, "uint32", f"{field}.step"),
            "data": np.ascontiguousarray(image, dtype=dtype.newbyteorder("<")).tobytes()}


def decode_image(msg: Any, field: str = "image") -> np.ndarray:
    """Inverse of :func:`image_fields`: (H, W[, C]) array, a copy."""
    if msg.encoding not in IMAGE_ENCODINGS:
        raise ValueError(f"{field}: unsupported encoding {msg.encoding!r}; supported: {sorted(IMAGE_ENCODINGS)}")
    dtype, channels = IMAGE_ENCODINGS[msg.encoding]
    row = msg.width * max(channels, 1) * dtype.itemsize
    if msg.step != row:
        raise ValueError(f"{field}: step {msg.step} does not match width {msg.width} x {msg.encoding} ({row})")
    expected = msg.height * row
    if len(msg.data) != expected:
        raise ValueError(f"{field}: {len(msg.data)} data bytes, expected {expected} for "
                         f"{msg.height}x{msg.width} {msg.encoding}")
    dt = dtype.newbyteorder(">" if msg.is_bigendian else "<")
    flat = as_array(bytes(msg.data) if isinstance(msg.data, list) else msg.data, dt)
    shape = (msg.height, msg.width) if channels == 0 else (msg.height, msg.width, channels)
    return flat.reshape(shape).astype(dtype, copy=True)


def camera_info_fields(k: np.ndarray, resolution: int, frame_id: str, stamp: int = 0) -> dict:
    """A ``sensor_msgs/CameraInfo`` for a square, undistorted pinhole camera with intrinsics ``k`` (3, 3)."""
    k = np.asarray(k, dtype=np.float64)
    if k.shape != (3, 3):
        raise ValueError(f"camera_info[{frame_id}]: intrinsics K must be 3x3, got {k.shape}")
    p = np.zeros((3, 4))
    p[:, :3] = k
    return {"header": {"stamp": stamp_fields(stamp), "frame_id": frame_id},
            "height": int(resolution), "width": int(resolution), "distortion_model": "plumb_bob",
            "d": [0.0] * 5, "k": k.ravel().tolist(), "r": np.eye(3).ravel().tolist(), "p": p.ravel().tolist(),
            "binning_x": 0, "binning_y": 0,
            "roi": {"x_offset": 0, "y_offset": 0, "height": 0, "width": 0, "do_rectify": False}}


# ---- observations -----------------------------------------------------------------------------------------------
def observation_fields(
    *,
    images: Mapping[str, np.ndarray],
    joint_names: Sequence[str],
    joint_pos: np.ndarray,
    joint_vel: np.ndarray,
    gripper_opening_m: float,
    gripper_open: bool,
    state: Mapping[str, float],
    episode_id: int,
    step_id: int,
    task: str,
    done: bool = False,
    success: bool = False,
    status: str = "",
    camera_k: Mapping[str, np.ndarray] | None = None,
    stamp_ns: int = 0,
) -> dict:
    """A ``MultiViewObservation`` as fields; ``images`` maps each of VIEW_NAMES to (H, W, 3) uint8; no
    ``camera_info`` when ``camera_k`` is None or empty."""
    missing = [v for v in VIEW_NAMES if v not in images]
    if missing:
        raise ValueError(f"images: missing view(s) {missing}; expected {list(VIEW_NAMES)}")
    joint_pos = np.asarray(joint_pos, dtype=np.float64)
    joint_vel = np.asarray(joint_vel, dtype=np.float64)
    if joint_pos.shape != (len(joint_names),) or joint_vel.shape != (len(joint_names),):
        raise ValueError(f"joint_state: {len(joint_names)} names but positions {joint_pos.shape} "
                         f"and velocities {joint_vel.shape}")
    res = images[VIEW_NAMES[0]].shape[0]
    fields = {"header": {"stamp": stamp_fields(stamp_ns), "frame_id": WORLD_FRAME},
              "episode_id": int_field(episode_id, "uint64", "episode_id"),
              "step_id": int_field(step_id, "uint64", "step_id"), "task": str(task)}
    for view in VIEW_NAMES:
        fields[view] = image_fields(images[view], OBSERVATION_ENCODING, field=view, frame_id=view, stamp=stamp_ns)
    fields["camera_info"] = ([camera_info_fields(camera_k[v], res, v, stamp_ns) for v in VIEW_NAMES]
                             if camera_k else [])
    fields["joint_state"] = {"header": {"stamp": stamp_fields(stamp_ns), "frame_id": ""},
                             "name": list(joint_names),
                             "position": float_sequence(joint_pos, "d", "joint_state.position"),
                             "velocity": float_sequence(joint_vel, "d", "joint_state.velocity"), "effort": []}
    fields.update({
        "gripper_opening_m": float(gripper_opening_m), "gripper_open": bool(gripper_open),
        "state_names": list(state.keys()),
        "state_values": float_sequence(np.fromiter(state.values(), dtype=np.float64, count=len(state)), "d",
                                       "state_values"),
        "done": bool(done), "success": bool(success), "status": str(status),
    })
    return fields


def episode_step_observation_fields(ep: Episode, t: int, *, episode_id: int, joint_names: Sequence[str],
                                    stamp_ns: int, camera_k: Mapping[str, np.ndarray] | None = None) -> dict:
    """Step ``t`` of a stored episode as ``MultiViewObservation`` fields (done on its last step)."""
    return observation_fields(
        images={v: ep.images[t, i] for i, v in enumerate(ep.view_names)}, joint_names=joint_names,
        joint_pos=ep.joint_pos[t], joint_vel=ep.joint_vel[t], gripper_opening_m=float(ep.gripper_opening_m[t]),
        gripper_open=bool(ep.gripper_open[t] >= 0.5), state=ep.state_dict(t), episode_id=episode_id, step_id=t,
        task=ep.task, done=t == len(ep) - 1, success=bool(ep.success[t]), camera_k=camera_k, stamp_ns=stamp_ns)


def decode_observation(msg: Any) -> dict:
    """Inverse of :func:`observation_fields`, plus ``images_array`` (V, H, W, 3) in VIEW_NAMES order."""
    images = {view: decode_image(getattr(msg, view), field=view) for view in VIEW_NAMES}
    shapes = {v: im.shape for v, im in images.items()}
    if len(set(shapes.values())) != 1:
        raise ValueError(f"images: views differ in shape {shapes}")
    if len(msg.state_names) != len(msg.state_values):
        raise ValueError(f"state_values: {len(msg.state_values)} values for {len(msg.state_names)} names")
    return {
        "images": images,
        "images_array": np.stack([images[v] for v in VIEW_NAMES]),
        "joint_names": list(msg.joint_state.name),
        "joint_pos": as_array(msg.joint_state.position, np.float64),
        "joint_vel": as_array(msg.joint_state.velocity, np.float64),
        "gripper_opening_m": float(msg.gripper_opening_m),
        "gripper_open": bool(msg.gripper_open),
        "state": dict(zip(msg.state_names, as_array(msg.state_values, np.float64).tolist())),
        "episode_id": int(msg.episode_id),
        "step_id": int(msg.step_id),
        "task": msg.task,
        "done": bool(msg.done),
        "success": bool(msg.success),
        "status": msg.status,
        "camera_k": {info.header.frame_id: np.asarray(info.k, dtype=np.float64).reshape(3, 3)
                     for info in msg.camera_info},
        "stamp_ns": stamp_ns(msg.header.stamp),
    }


# ---- actions ----------------------------------------------------------------------------------------------------
def action_fields(action: np.ndarray, *, episode_id: int, step_id: int, yaw_delta_rad: float = 0.0,
                  stamp_ns: int = 0) -> dict:
    """``action`` = (dx_m, dy_m, dz_m, gripper) with gripper >= 0.5 meaning open, as ``Action`` fields."""
    a = np.asarray(action, dtype=np.float64)
    if a.shape != (ACTION_DIM,):
        raise ValueError(f"action: expected shape (4,) = (dx_m, dy_m, dz_m, gripper), got {a.shape}")
    return {"header": {"stamp": stamp_fields(stamp_ns), "frame_id": WORLD_FRAME},
            "episode_id": int_field(episode_id, "uint64", "episode_id"),
            "step_id": int_field(step_id, "uint64", "step_id"),
            "ee_delta_m": {"x": float(a[0]), "y": float(a[1]), "z": float(a[2])},
            "yaw_delta_rad": float(yaw_delta_rad), "gripper_open": bool(a[3] >= 0.5)}


def decode_action(msg: Any) -> np.ndarray:
    """(4,) float64 (dx_m, dy_m, dz_m, 1 open / 0 closed)."""
    d = msg.ee_delta_m
    return np.array([d.x, d.y, d.z, 1.0 if msg.gripper_open else 0.0], dtype=np.float64)


# ---- episode chunks ---------------------------------------------------------------------------------------------
def episode_chunk_fields(ep: Episode, *, actor_id: str, episode_id: int, chunk_index: int = 0,
                         last_chunk: bool = True, demo: bool = False) -> dict:
    """An episode (or a slice of one) as ``EpisodeChunk`` fields; ``meta`` travels as JSON in ``meta_json``."""
    return {
        "header": {"stamp": stamp_fields(0), "frame_id": ""},
        "seed": int_field(ep.seed, "int64", "seed"), "description": ep.description,
        "meta_json": json.dumps(ep.meta, sort_keys=True), "demo": bool(demo), "actor_id": str(actor_id),
        "episode_id": int_field(episode_id, "uint64", "episode_id"),
        "chunk_index": int_field(chunk_index, "uint32", "chunk_index"),
        "last_chunk": bool(last_chunk), "task": ep.task, "num_steps": int_field(len(ep), "uint32", "num_steps"),
        "resolution": int_field(ep.resolution, "uint32", "resolution"),
        "view_names": list(ep.view_names), "images": np.ascontiguousarray(ep.images).tobytes(),
        "joint_dim": int_field(ep.joint_pos.shape[1], "uint32", "joint_dim"),
        "joint_pos": float_sequence(ep.joint_pos, "f", "joint_pos"),
        "joint_vel": float_sequence(ep.joint_vel, "f", "joint_vel"),
        "gripper_open": float_sequence(ep.gripper_open, "f", "gripper_open"),
        "gripper_opening_m": float_sequence(ep.gripper_opening_m, "f", "gripper_opening_m"),
        "action_dim": int_field(ep.action.shape[1], "uint32", "action_dim"), "actions": float_sequence(ep.action, "f", "actions"),
        "rewards": float_sequence(ep.reward, "f", "rewards"),
        "stages": array.array("h", np.ascontiguousarray(ep.stage, dtype="<i2").tobytes()),
        "success": [bool(s) for s in ep.success],
        "state_names": list(ep.state_names), "state_values": float_sequence(ep.state, "f", "state_values"),
    }


_CHUNK_STRINGS = ("actor_id", "task", "description", "meta_json")
_CHUNK_STRING_LISTS = ("view_names", "state_names")
_CHUNK_SEQUENCES = {"images": 1, "joint_pos": 4, "joint_vel": 4, "gripper_open": 4, "gripper_opening_m": 4,
                    "actions": 4, "rewards": 4, "stages": 2, "success": 1, "state_values": 4}


def episode_chunk_nbytes(msg: Any) -> int:
    """Bytes an ``EpisodeChunk`` carries: every sequence at its element size plus every string (UTF-8), i.e. what
    it costs to hold and store, within a few bytes of its CDR size."""
    n = sum(len(getattr(msg, f)) * size for f, size in _CHUNK_SEQUENCES.items())
    n += sum(len(getattr(msg, f).encode("utf-8", "surrogatepass")) for f in _CHUNK_STRINGS)
    n += sum(len(s.encode("utf-8", "surrogatepass")) + 4 for f in _CHUNK_STRING_LISTS for s in getattr(msg, f))
    return n


def _json_depth(value: Any) -> int:
    """Nesting depth of decoded JSON (a scalar 0, ``[]`` 1), without recursion."""
    depth, stack = 0, [(value, 1)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, (dict, list)):
            depth = max(depth, level)
            stack.extend((v, level + 1) for v in (item.values() if isinstance(item, dict) else item))
    return depth


def decode_meta_json(text: str) -> dict:
    """``meta_json`` as a dict; ValueError unless it is a JSON object nested at most ``META_MAX_DEPTH`` deep."""
    try:
        meta = json.loads(text) if text else {}
    except json.JSONDecodeError:
        raise ValueError(f"meta_json: expected a JSON object, got {text[:60]!r}") from None
    except RecursionError:
        raise ValueError(f"meta_json: nested deeper than META_MAX_DEPTH {META_MAX_DEPTH} "
                         f"(the decoder ran out of stack)") from None
    if not isinstance(meta, dict):
        raise ValueError(f"meta_json: expected a JSON object, got {type(meta).__name__}")
    if _json_depth(meta) > META_MAX_DEPTH:
        raise ValueError(f"meta_json: nested {_json_depth(meta)} deep, more than META_MAX_DEPTH {META_MAX_DEPTH}")
    return meta


def decode_episode_chunk(msg: Any, max_bytes: int | None = None) -> Episode:
    """Inverse of :func:`episode_chunk_fields` (the ``demo`` flag is the chunk's, not the Episode's: read
    ``msg.demo``). ``max_bytes``: refuse a chunk whose :func:`episode_chunk_nbytes` is larger, before decoding."""
    if max_bytes is not None:
        nbytes = episode_chunk_nbytes(msg)
        if nbytes > max_bytes:
            raise ValueError(f"chunk: {nbytes} bytes (arrays and strings), more than max_message_bytes {max_bytes}")
    for field in ("actor_id", "task", "view_names", "state_names"):
        names = getattr(msg, field)
        too_long = [n for n in ([names] if isinstance(names, str) else names) if len(n) > MAX_NAME_CHARS]
        if too_long:
            raise ValueError(f"{field}: a name of {len(too_long[0])} characters, more than MAX_NAME_CHARS "
                             f"{MAX_NAME_CHARS}")
    t, v, r = int(msg.num_steps), len(msg.view_names), int(msg.resolution)
    images = as_array(msg.images, np.uint8)
    if images.size != t * v * r * r * 3:
        raise ValueError(f"images: {images.size} bytes, expected {t}x{v}x{r}x{r}x3")
    meta = decode_meta_json(msg.meta_json)

    def column(field: str, cols: int | None, dtype=np.float32) -> np.ndarray:
        a = as_array(getattr(msg, field), dtype)
        want = t * cols if cols is not None else t
        if a.size != want:
            raise ValueError(f"{field}: {a.size} values, expected {want}")
        return a.reshape((t, cols) if cols is not None else (t,)).copy()

    return Episode(
        task=msg.task, seed=int(msg.seed), images=images.reshape(t, v, r, r, 3).copy(),
        joint_pos=column("joint_pos", msg.joint_dim), joint_vel=column("joint_vel", msg.joint_dim),
        gripper_open=column("gripper_open", None), gripper_opening_m=column("gripper_opening_m", None),
        action=column("actions", msg.action_dim), state=column("state_values", len(msg.state_names)),
        reward=column("rewards", None), stage=column("stages", None, np.dtype("<i2")).astype(np.int16),
        success=np.asarray(list(msg.success), dtype=np.bool_), state_names=tuple(msg.state_names),
        view_names=tuple(msg.view_names), description=msg.description, meta=meta,
    )
