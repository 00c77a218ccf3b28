"""The gated reward program of a training run, and dense rewards of Episodes from it (paper §3.2, Eq. 1's r_t).

    program = run_reward_program("phone_on_base", demos, run_dir)    # gated once, then read from RUN_DIR
    episode = with_program_rewards(episode, program)                 # reward[t] = program(state[t])

The program is the offline plan compiler's (config/recognize.yaml ``backend``), accepted by the gate on the
run's own demos; its source is kept in RUN_DIR/reward_program.py so a resumed run labels with the same program.
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Sequence

from robohorizon_nodes.config import load_section
from robohorizon_nodes.recognize.config import RecognizeConfig
from robohorizon_nodes.recognize.contract import RewardProgram
from robohorizon_nodes.recognize.label import gated_offline_program, label_episodes
from robohorizon_nodes.train.atomic import atomic_write_text

PROGRAM_FILE = "reward_program.py"


def run_reward_program(task: str, demos: Sequence, run_dir: str | os.PathLike,
                       cfg: RecognizeConfig | None = None) -> RewardProgram:
    """RUN_DIR's program if it has one, else the plan compiler's program gated on ``demos`` (saved there)."""
    path = Path(run_dir) / PROGRAM_FILE
    if path.is_file():
        return RewardProgram(path.read_text(), backend="offline", model="saved")
    program = gated_offline_program(task, demos=list(demos), cfg=cfg)
    atomic_write_text(path, program.source)
    return program


def with_program_rewards(episodes, program: RewardProgram, cfg: RecognizeConfig | None = None):
    """Episode(s) with ``reward`` replaced by the program's reward of each step's task state (one sandbox call)."""
    single = not isinstance(episodes, (list, tuple))
    batch = [episodes] if single else list(episodes)
    labels = label_episodes(batch, program, cfg if cfg is not None else load_section("recognize"))
    out = [dataclasses.replace(ep, reward=r) for ep, (r, _) in zip(batch, labels)]
    return out[0] if single else out
