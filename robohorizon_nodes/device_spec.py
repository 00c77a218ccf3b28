"""The device setting's spelling, without torch (config sections and CLIs check it before torch is imported):
``auto`` (CUDA when torch sees one, else the CPU), ``cpu``, ``cuda`` or ``cuda:<i>``; torch_device.py resolves it."""

from __future__ import annotations

import re

DEVICE_HELP = "auto (CUDA when present, else CPU), cpu, cuda or cuda:<index>"
_SPEC = re.compile(r"^(auto|cpu|cuda(:\d+)?)$")


def check_device_spec(spec: str) -> str:
    if not isinstance(spec, str) or not _SPEC.match(spec):
        raise ValueError(f"device must be {DEVICE_HELP}; got {spec!r}")
    return spec
