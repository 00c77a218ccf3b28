"""Replay batches (CONTRACT.md "Replay batch") <-> ``SampleBatch`` responses: features travel as little-endian
float16 bytes (the replay caches them as float16), frames for an online encoder as uint8 bytes, the rest as typed
arrays.

    response = batch_to_response(replay.sample(...), response, replay_steps=n, online_steps_inserted=m)
    batch, online_steps_inserted = response_to_batch(response)   # learner_node (its env-step clock); ValueError if bad
"""

from __future__ import annotations

import array

import numpy as np

_FLOAT_FIELDS = {"action": "actions", "reward": "rewards"}
_BOOL_FIELDS = ("is_first", "is_demo", "success")
_INT_FIELDS = ("horizon_id", "steps_to_horizon_end")


def batch_to_response(batch: dict[str, np.ndarray], response, replay_steps: int, online_steps_inserted: int = 0):
    """A replay batch into ``response``: cached ``feat``, or uint8 ``frames`` + ``front`` from a replay serving
    frames; ``proprio`` when the batch has it."""
    b, t = batch["reward"].shape
    response.ok, response.message = True, ""
    response.batch_size, response.sequence_length = b, t
    response.feature_dtype = "float16"
    if "feat" in batch:
        response.num_tokens, response.feature_dim = (int(x) for x in batch["feat"].shape[2:])
        response.features = np.ascontiguousarray(batch["feat"], dtype="<f2").tobytes()
    else:
        response.num_tokens, response.feature_dim, response.features = 0, 0, b""
    if "frames" in batch:
        views, size = int(batch["frames"].shape[2]), int(batch["frames"].shape[3])
        response.frame_views, response.frame_size = views, size
        response.frames = np.ascontiguousarray(batch["frames"], np.uint8).tobytes()   # bytes (FINDINGS.md)
        response.front = np.ascontiguousarray(batch["front"], np.uint8).tobytes()
    if "proprio" in batch:
        response.proprio_dim = int(batch["proprio"].shape[-1])
        response.proprio = array.array("f", np.ascontiguousarray(batch["proprio"], np.float32).tobytes())
    response.action_dim = int(batch["action"].shape[-1])
    for key, field in _FLOAT_FIELDS.items():
        setattr(response, field, array.array("f", np.ascontiguousarray(batch[key], np.float32).tobytes()))
    for key in _BOOL_FIELDS:
        setattr(response, key, np.asarray(batch[key], bool).ravel().tolist())
    for key in _INT_FIELDS:
        setattr(response, key, array.array("i", np.ascontiguousarray(batch[key], np.int32).tobytes()))
    response.replay_steps, response.online_steps_inserted = int(replay_steps), int(online_steps_inserted)
    return response


def response_to_batch(response) -> tuple[dict[str, np.ndarray], int]:
    """-> (batch with float32 ``feat`` -- or uint8 ``frames`` and ``front`` from a replay serving frames -- and
    float32 ``proprio`` when sent, the replay's monotonic ``online_steps_inserted``); ValueError naming the field
    that does not fit."""
    b, t, n, d = (int(response.batch_size), int(response.sequence_length), int(response.num_tokens),
                  int(response.feature_dim))
    views, size = int(response.frame_views), int(response.frame_size)
    batch = {}
    if views:
        batch["frames"] = _raw(response, "frames", (b, t, views, size, size, 3))
        batch["front"] = _raw(response, "front", (b, t, size, size, 3))
    else:
        if response.feature_dtype != "float16":
            raise ValueError(f"SampleBatch.feature_dtype: expected float16, got {response.feature_dtype!r}")
        raw = bytes(response.features)
        if len(raw) != b * t * n * d * 2:
            raise ValueError(f"SampleBatch.features: {len(raw)} bytes, expected {b}x{t}x{n}x{d}x2")
        batch["feat"] = np.frombuffer(raw, "<f2").reshape(b, t, n, d).astype(np.float32)
    if int(response.proprio_dim):
        batch["proprio"] = _column(response, "proprio", np.float32, (b, t, int(response.proprio_dim)))
    a = int(response.action_dim)
    shapes = {"action": (b, t, a), "reward": (b, t)}
    for key, field in _FLOAT_FIELDS.items():
        batch[key] = _column(response, field, np.float32, shapes[key])
    for key in _BOOL_FIELDS:
        batch[key] = _column(response, key, bool, (b, t))
    for key in _INT_FIELDS:
        batch[key] = _column(response, key, np.int32, (b, t))
    return batch, int(response.online_steps_inserted)


def _column(response, field: str, dtype, shape: tuple[int, ...]) -> np.ndarray:
    values = np.asarray(getattr(response, field), dtype=dtype)
    if values.size != int(np.prod(shape)):
        raise ValueError(f"SampleBatch.{field}: {values.size} values, expected {shape}")
    return values.reshape(shape)


def _raw(response, field: str, shape: tuple[int, ...]) -> np.ndarray:
    raw = bytes(getattr(response, field))
    if len(raw) != int(np.prod(shape)):
        raise ValueError(f"SampleBatch.{field}: {len(raw)} bytes, expected {'x'.join(map(str, shape))}")
    return np.frombuffer(raw, np.uint8).reshape(shape).copy()   # writable, as torch.from_numpy wants
