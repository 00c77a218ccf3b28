"""Lock-step bookkeeping of a driver: which action it may accept next, and why it rejects the others.

A driver publishes observation ``step_id = k`` and then accepts exactly one action carrying ``step_id = k`` and
the current ``episode_id``. Anything else — stale or future step ids, another episode, NaN/inf, a displacement
beyond ``max_delta_m`` on any axis, a yaw beyond ``max_yaw_delta_rad``, an action after the episode ended — is
rejected with a reason and leaves the episode untouched (no physics step, no step-id change).
Out-of-range actions are rejected rather than clipped so a policy bug shows up instead of being hidden.
"""

from __future__ import annotations

import dataclasses
import math

from robohorizon_nodes.data.action_space import SIM_RANGE_TOLERANCE


@dataclasses.dataclass
class LockstepGate:
    max_delta_m: float
    max_yaw_delta_rad: float
    episode_id: int = 0
    step_id: int = 0
    active: bool = False        # an episode is running (after a reset, until done)
    accepted: int = 0
    rejected: int = 0
    # Tolerance for float32 round-off of a policy that outputs exactly max_delta_m: the sim range's own slack,
    # so whatever the replay would store, the driver accepts.
    tolerance: float = SIM_RANGE_TOLERANCE

    def start_episode(self) -> int:
        self.episode_id += 1
        self.step_id = 0
        self.active = True
        return self.episode_id

    def check(self, episode_id: int, step_id: int, delta_m: tuple[float, float, float], yaw_delta_rad: float
              ) -> str | None:
        """``None`` if this action may be applied now, else a one-line reason."""
        reason = self._reason(episode_id, step_id, delta_m, yaw_delta_rad)
        if reason:
            self.rejected += 1
        return reason

    def _reason(self, episode_id, step_id, delta_m, yaw_delta_rad) -> str | None:
        if not self.active:
            return "no episode running: call reset first (or the episode has ended)"
        if episode_id != self.episode_id:
            return f"action for episode {episode_id}, current episode is {self.episode_id}"
        if step_id != self.step_id:
            kind = "stale" if step_id < self.step_id else "future"
            return f"{kind} action: step_id {step_id}, expected {self.step_id}"
        values = [*delta_m, yaw_delta_rad]
        if not all(math.isfinite(v) for v in values):
            return f"non-finite action {values}"
        limit = self.max_delta_m * (1 + self.tolerance)
        over = [f"{axis}={v:+.4f} m" for axis, v in zip("xyz", delta_m) if abs(v) > limit]
        if over:
            return f"displacement beyond max_delta_m={self.max_delta_m} m: {', '.join(over)}"
        if abs(yaw_delta_rad) > self.max_yaw_delta_rad * (1 + self.tolerance):
            return f"yaw_delta_rad={yaw_delta_rad:+.4f} beyond max_yaw_delta_rad={self.max_yaw_delta_rad}"
        return None

    def advance(self, done: bool) -> None:
        self.accepted += 1
        self.step_id += 1
        if done:
            self.active = False
