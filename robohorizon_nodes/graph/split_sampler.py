"""One learner batch asked of the replay in equal parts, for batches over the replay's message cap.

    sampler = SplitSampler(port, parts=6)      # port: learner_cycle.py's sampler port (send / poll / idle / ready)
    sampler.send(48, 50, demo_only=False)      # asks for 8 sequences, then the next 8 once those came, ...
    sampler.poll() -> (batch, online_steps_inserted) | None     # the 48 sequences once every part is in

Why: with agent.mae_online the replay serves four-view frames, and MV-MWM's 48 x 50 batch at 96 px is 316 MiB, five
times replay.max_message_bytes (one DDS message that size stalls the node, FINDINGS.md). ``parts`` comes from
data/replay_config.py ``sample_parts``. The parts go one at a time through the same port, so its deadline and
backoff apply to each; a part the port gave up on (its poll returned None and it went idle) is asked again, and the
parts already in are kept. Rows keep their order: part 0's sequences first. Each part is its own draw with the
replay's demo share; env steps are the newest part's ``online_steps_inserted`` (the counter only grows).
"""

from __future__ import annotations

import numpy as np


class SplitSampler:
    def __init__(self, port, parts: int):
        if int(parts) < 1:
            raise ValueError(f"parts must be >= 1, got {parts}")
        self.port, self.parts = port, int(parts)
        self._request: tuple[int, int, bool] | None = None   # (sequences per part, seq_len, demo_only) in progress
        self._got: list[dict] = []
        self._steps = 0

    @property
    def idle(self) -> bool:
        return self._request is None and self.port.idle

    def ready(self) -> bool:
        return self.port.ready()

    def send(self, batch_size: int, seq_len: int, demo_only: bool) -> None:
        if batch_size % self.parts:
            raise ValueError(f"batch_size {batch_size} is not a multiple of the {self.parts} parts")
        self._request, self._got = (batch_size // self.parts, seq_len, demo_only), []
        self.port.send(*self._request)

    def poll(self):
        if self._request is None:
            return self.port.poll()
        reply = self.port.poll()
        if reply is not None:
            batch, steps = reply
            self._got.append(batch)
            self._steps = max(self._steps, int(steps))
            if len(self._got) == self.parts:
                parts, self._got, self._request = self._got, [], None
                return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}, self._steps
        if self.port.idle and self.port.ready():   # the next part, or again the one the port gave up on
            self.port.send(*self._request)
        return None
