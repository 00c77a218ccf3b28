"""The demos a KMV-MAE pretraining run trains and is evaluated on: loaded from episode stores, with their reward
labels, split into training and held-out episodes per task (paper §3.3).

Rewards (``SenseConfig.reward_source``):
    auto      the reward labels the Recognize step wrote into the store (``robohorizon reward --task T --demos DIR``,
              or ``robohorizon demos ... --reward-program FILE``: each episode's ``meta["reward_labels"]``). A store
              without them is an error telling the user to run that step first; nothing here imports recognize/.
    episode   each episode's ``reward`` column as stored, labelled or not.
"""

from __future__ import annotations

import numpy as np

from robohorizon_nodes.data.episode_store import EpisodeStore
from robohorizon_nodes.sense.config import SenseConfig
from robohorizon_nodes.sense.pretrain import KMVMAEPretrainer


def load_demos(demo_dirs: list[str], tasks: list[str]) -> dict[str, list]:
    """{task: [Episode, ...]} from one or more EpisodeStore directories, keeping only ``tasks``."""
    stores = [EpisodeStore(d, create=False) for d in demo_dirs]
    found = {t: [ep for store in stores for ep in store.episodes_of(t)] for t in tasks}
    missing = [t for t, eps in found.items() if not eps]
    if missing:
        raise ValueError(f"no demos of task(s) {missing} in {demo_dirs}")
    return found


def demo_rewards(demos: dict[str, list], source: str = "auto") -> tuple[dict[str, list[np.ndarray]], str]:
    """Per-frame rewards {task: [(T,) float32, ...]} for the demos, and a note of where they came from."""
    rewards, notes = {}, []
    for task, episodes in demos.items():
        if source == "auto":
            unlabelled = [ep.seed for ep in episodes if ep.reward_labels is None]
            if unlabelled:
                raise ValueError(
                    f"task {task}: {len(unlabelled)} of {len(episodes)} demos (seeds {unlabelled[:5]}) have no reward "
                    f"labels; run `robohorizon reward --task {task} --demos DIR` on their store first "
                    f"(or --set reward_source=episode to train on the stored reward column)")
            programs = sorted({str(ep.reward_labels.get("program_sha256", "?"))[:12] for ep in episodes})
            notes.append(f"{task}: store reward labels (program {', '.join(programs)})")
        else:
            notes.append(f"{task}: episode.reward")
        rewards[task] = [ep.reward.astype(np.float32) for ep in episodes]
    return rewards, "; ".join(notes)


def split_holdout(demos: dict[str, list], holdout: int) -> tuple[list, list]:
    """The last ``holdout`` items of every task's list are held out (never trained on)."""
    train, held = [], []
    for task, items in demos.items():
        if len(items) <= holdout:
            raise ValueError(f"task {task}: {len(items)} demos, need more than holdout_episodes={holdout}")
        train += items[: len(items) - holdout]
        held += items[len(items) - holdout:]
    return train, held


def build_pretrainer(cfg: SenseConfig, demo_dirs: list[str], tasks: list[str], run_dir) -> KMVMAEPretrainer:
    """Demos, their rewards and the held-out split, handed to a fresh :class:`KMVMAEPretrainer`."""
    demos = load_demos(demo_dirs, tasks)
    rewards, source_note = demo_rewards(demos, cfg.reward_source)
    train, held = split_holdout(demos, cfg.holdout_episodes)
    train_r, held_r = split_holdout(rewards, cfg.holdout_episodes)
    return KMVMAEPretrainer(cfg, run_dir, train, train_r, held, held_r, reward_source_used=source_note)
