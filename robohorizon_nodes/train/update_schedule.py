"""When a learner may update, the same for the one-process loop (train/loop.py) and the graph's learner_node
(MV-MWM via ../shared/design/MVMWM_DEFAULTS.md): ``pretrain_updates`` updates on demo batches only, then one update
per ``train_ratio`` env steps collected by the actors.

    schedule = UpdateSchedule(pretrain_updates=1000, train_ratio=16)
    schedule.demo_only(updates_done)              # True while pretraining
    schedule.may_update(updates_done, env_steps)  # False: wait for the actors (the batch is kept)
    schedule.rl_update_due(rl_updates_done, env_steps)   # the same test counted from the end of pretraining
"""

from __future__ import annotations


class UpdateSchedule:
    def __init__(self, pretrain_updates: int, train_ratio: int):
        if pretrain_updates < 0 or train_ratio < 1:
            raise ValueError(f"pretrain_updates must be >= 0 and train_ratio >= 1, got {pretrain_updates}, "
                             f"{train_ratio}")
        self.pretrain_updates, self.train_ratio = int(pretrain_updates), int(train_ratio)

    def demo_only(self, updates_done: int) -> bool:
        return updates_done < self.pretrain_updates

    def rl_update_due(self, rl_updates_done: int, env_steps: int) -> bool:
        """One more update after pretraining, given ``rl_updates_done`` of them and ``env_steps`` collected."""
        return rl_updates_done < env_steps // self.train_ratio

    def may_update(self, updates_done: int, env_steps: int) -> bool:
        if self.demo_only(updates_done):
            return True
        return self.rl_update_due(updates_done - self.pretrain_updates, env_steps)
