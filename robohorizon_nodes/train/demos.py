"""The demo store as a run reads it: generating the scripted expert's demos, loading them, writing the reward
program's labels into them, and filling the replay's demo pool from them.

    generate_demos("phone_on_base", 50, "runs/demos", resolution=64)
    label_store("runs/demos", "phone_on_base", program, recognize_cfg)       # what `robohorizon reward` writes
    fill_demo_pool(replay, "runs/demos", "phone_on_base", program, recognize_cfg)   # idempotent: a resume completes it
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.episode_store import EpisodeStore
from robohorizon_nodes.recognize.label import label_episodes
from robohorizon_nodes.train.rewards import with_program_rewards


def fill_demo_pool(replay, demos_dir: str | os.PathLike, task: str, program=None, recognize_cfg=None,
                   printer=print) -> int:
    """Every demo of ``task`` in the store into the replay's demo pool (key "demo-<seed>"; demos already there are
    skipped, so a run interrupted while filling completes it on resume). Rewards: ``program``'s (with
    ``recognize_cfg``), or with ``program`` None the labels `robohorizon reward` wrote into the store -- a store of
    ``task`` episodes without them, or without any, raises ValueError. Returns how many were inserted."""


    store = EpisodeStore(demos_dir, create=False)
    if program is None:
        check_labelled(store, task)
    rows = [i for i in store.indices_of(task) if f"demo-{int(store.index[i]['seed'])}" not in replay]
    if not rows:
        return 0
    t0 = time.monotonic()
    states = [store.load(i, with_images=False) for i in rows]
    labelled = states if program is None else with_program_rewards(states, program, recognize_cfg)
    for n, (i, lab) in enumerate(zip(rows, labelled)):
        episode = dataclasses.replace(store.load(i), reward=lab.reward)
        replay.insert(episode, demo=True, key=f"demo-{int(episode.seed)}")
        if n % 10 == 0 or n + 1 == len(rows):
            printer(f"[replay] demo {n + 1}/{len(rows)} encoded into the demo pool")
    returns = [float(d.reward.sum()) for d in labelled]
    printer(f"[replay] {len(rows)} demos in {time.monotonic() - t0:.0f} s ({replay.num_steps('demo')} demo steps); "
            f"demo returns {min(returns):.1f}..{max(returns):.1f}")
    return len(rows)


def check_labelled(store, task: str) -> None:
    """ValueError unless ``store`` (an EpisodeStore) holds episodes of ``task``, each with reward labels."""
    rows = store.indices_of(task)
    if not rows:
        raise ValueError(f"demo store {store.root}: no episodes of task {task}")
    unlabelled = [int(store.index[i]["seed"]) for i in rows if store.load(i, with_images=False).reward_labels is None]
    if unlabelled:
        raise ValueError(f"demo store {store.root}: {len(unlabelled)} of {len(rows)} {task} episodes have no reward "
                         f"labels (seeds {unlabelled[:5]}...); label them first: robohorizon reward --task {task} "
                         f"--demos {store.root}")


def load_demo_store(directory: str | os.PathLike, task: str, with_images: bool = True) -> list:

    episodes = EpisodeStore(directory, create=False).episodes_of(task, with_images=with_images)
    if not episodes:
        raise ValueError(f"{directory} holds no episodes of {task}")
    return episodes


def label_store(directory: str | os.PathLike, task: str, program, recognize_cfg) -> None:
    """Write ``program``'s rewards and stages into the store's episodes of ``task`` (what `robohorizon reward`
    does; KMV-MAE pretraining reads these labels)."""

    store = EpisodeStore(directory, create=False)
    rows = store.indices_of(task)
    labels = label_episodes([store.load(i, with_images=False) for i in rows], program, recognize_cfg)
    provenance = {"program_sha256": program.sha256, "backend": program.backend, "model": program.model,
                  "written_by": "robohorizon train"}
    for i, (rewards, stages) in zip(rows, labels):
        store.write_reward_labels(i, rewards, stages, provenance)


def generate_demos(task: str, count: int, out: str | os.PathLike, resolution: int, printer=print) -> Path:
    """``count`` successful scripted-expert demos (seeds from 0, failures skipped) into an episode store."""
    # the simulator only here: replay_node fills its demo pool with this module and never loads PyBullet
    from robohorizon_nodes.sim.env import rollout_expert  # noqa: PLC0415
    from robohorizon_nodes.sim.scene import Scene  # noqa: PLC0415

    store = EpisodeStore(out)
    seed = 0
    with Scene(load_section("sim", preset="cpu", overrides={"resolution": resolution})) as scene:
        while len(store) < count:
            if seed >= 3 * count + 10:
                raise RuntimeError(f"the expert for {task} succeeded on only {len(store)} of {seed} seeds")
            episode = rollout_expert(scene, task, seed)
            if episode.succeeded:
                store.append(episode)
                printer(f"demo {len(store)}/{count}: seed {seed}, {len(episode)} steps")
            seed += 1
    return Path(out)
