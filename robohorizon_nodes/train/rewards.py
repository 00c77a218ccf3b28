"""The gated reward program of a training run, and dense rewards of Episodes from it (paper §3.2, Eq. 1's r_t).

    program = run_reward_program("phone_on_base", demos, run_dir)    # gated once, then read from RUN_DIR
    episode = with_program_rewards(episode, program)                 # reward[t] = program(state[t])
    rewards = step_rewards(program)(state_names, state)              # the same for (T, S) states: the
                                                                     # Collector's rewards by step id

The program is the offline plan compiler's (config/recognize.yaml ``backend``), accepted by the gate on the
run's own demos; its source is kept in RUN_DIR/reward_program.py so a resumed run labels with the same program.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Callable, NamedTuple, Sequence

import numpy as np

from robohorizon_nodes.config import load_section
from robohorizon_nodes.recognize.config import RecognizeConfig
from robohorizon_nodes.recognize.contract import RewardProgram
from robohorizon_nodes.recognize.label import gated_offline_program, label_episodes
from robohorizon_nodes.data.atomic import atomic_write

PROGRAM_FILE = "reward_program.py"


def run_reward_program(task: str, demos: Sequence, run_dir: str | os.PathLike,
                       cfg: RecognizeConfig | None = None) -> RewardProgram:
    """RUN_DIR's program if it has one, else the plan compiler's program gated on ``demos`` (saved there)."""
    path = Path(run_dir) / PROGRAM_FILE
    if path.is_file():
        return RewardProgram(path.read_text(), backend="offline", model="saved")
    program = gated_offline_program(task, demos=list(demos), cfg=cfg)
    atomic_write(path, lambda f: f.write(program.source.encode()))
    return program


def with_program_rewards(episodes, program: RewardProgram, cfg: RecognizeConfig | None = None):
    """Episode(s) with ``reward`` replaced by the program's reward of each step's task state (one sandbox call)."""
    single = not isinstance(episodes, (list, tuple))
    batch = [episodes] if single else list(episodes)
    labels = label_episodes(batch, program, cfg if cfg is not None else load_section("recognize"))
    out = [dataclasses.replace(ep, reward=r) for ep, (r, _) in zip(batch, labels)]
    return out[0] if single else out


class _States(NamedTuple):   # what label_episodes reads of an episode
    state_names: tuple[str, ...]
    state: np.ndarray


def step_rewards(program: RewardProgram, cfg: RecognizeConfig | None = None
                 ) -> Callable[[Sequence[str], np.ndarray], np.ndarray]:
    """``rewards(state_names, state (T, S)) -> (T,) float32``: the program's reward of each step (one sandbox call),
    the same values :func:`with_program_rewards` gives the episode those states belong to."""
    cfg = cfg if cfg is not None else load_section("recognize")

    def rewards(state_names: Sequence[str], state: np.ndarray) -> np.ndarray:
        return label_episodes([_States(tuple(state_names), state)], program, cfg)[0][0]
    return rewards
