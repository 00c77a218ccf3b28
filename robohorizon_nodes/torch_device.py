"""Where training tensors live: the ``device`` setting (``auto``, ``cpu``, ``cuda``, ``cuda:<i>``; spelled and checked
in device_spec.py) of the learners (``train.device``, ``robohorizon train --device``, the learner node's
``train.device`` parameter) resolved to a torch.device, and batches moved there.

    device = resolve_device("auto")          # CUDA when torch sees one, else the CPU
    to_device(np_array, device)              # a tensor on ``device``; from pinned host memory on CUDA

``auto`` is the default so that a workstation with a GPU uses it without a flag; on a machine without CUDA it is the
CPU and nothing changes. Policies that act (actors, evaluation) stay on the CPU: one 5 ms step per observation
gains nothing from a GPU round trip (docs/train.md). Checkpoints are written from whatever device and always read
with ``map_location="cpu"`` first, so either kind of machine loads the other's.
"""

from __future__ import annotations

import numpy as np
import torch

from robohorizon_nodes.device_spec import check_device_spec


def resolve_device(spec: str | torch.device) -> torch.device:
    """The torch.device for ``spec``; ValueError (naming what this machine has) for CUDA that is not there."""
    if isinstance(spec, torch.device):
        spec = str(spec)
    check_device_spec(spec)
    if spec == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    device = torch.device(spec)
    if device.type == "cuda":
        if not torch.cuda.is_available():
            raise ValueError(f"device {spec!r}: torch sees no CUDA device on this machine (torch {torch.__version__},"
                             f" built with CUDA {torch.version.cuda}); use device=cpu or auto")
        index = 0 if device.index is None else device.index
        if index >= torch.cuda.device_count():
            raise ValueError(f"device {spec!r}: this machine has {torch.cuda.device_count()} CUDA device(s)")
    return device


def to_device(array, device: torch.device, dtype: np.dtype | None = None) -> torch.Tensor:
    """``array`` (numpy or tensor) as a tensor on ``device``; on CUDA copied from pinned memory, asynchronously."""
    if torch.is_tensor(array):
        tensor = array
    else:
        tensor = torch.from_numpy(np.ascontiguousarray(array if dtype is None else np.asarray(array, dtype)))
    if tensor.device == device or device.type == "cpu":
        return tensor.to(device)
    return tensor.pin_memory().to(device, non_blocking=True)
