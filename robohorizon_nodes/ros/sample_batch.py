"""Replay batches (CONTRACT.md "Replay batch") <-> ``SampleBatch`` responses: features travel as little-endian
float16 bytes (the replay caches them as float16), the rest as typed arrays.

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
    b, t, n, d = batch["feat"].shape
    response.ok, response.message = True, ""
    response.batch_size, response.sequence_length, response.num_tokens, response.feature_dim = b, t, n, d
    response.feature_dtype = "float16"
    response.features = np.ascontiguousarray(batch["feat"], dtype="<f2").tobytes()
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
    """-> (batch with float32 ``feat``, the replay's monotonic ``online_steps_inserted``); ValueError naming the field
    that does not fit."""
    b, t, n, d = (int(response.batch_size), int(response.sequence_length), int(response.num_tokens),
                  int(response.feature_dim))
    if response.feature_dtype != "float16":
        raise ValueError(f"SampleBatch.feature_dtype: expected float16, got {response.feature_dtype!r}")
    raw = bytes(response.features)
    if len(raw) != b * t * n * d * 2:
        raise ValueError(f"SampleBatch.features: {len(raw)} bytes, expected {b}x{t}x{n}x{d}x2")
    batch = {"feat": np.frombuffer(raw, "<f2").reshape(b, t, n, d).astype(np.float32)}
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
