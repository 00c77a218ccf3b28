"""The Collector a run's episodes go through, built in one place for training (cli/train.py) and for evaluating a
saved run (results/run_eval.py), so both run the same env, features and rewards:

    collector = open_collector(task, sim_cfg, encoder, policy, program, recognize_cfg, max_steps=200)
    ...
    collector.env.close()

- the simulator renders at the encoder's resolution, whatever ``sim_cfg`` says (the features need it);
- under agent.mae_online the policy carries its own front encoder (the MAE the learner trains, exported with its
  weights) and acts on that, not on the frozen encoder the run started from;
- returns come from the run's gated reward program.
"""

from __future__ import annotations

import dataclasses

from robohorizon_nodes.sim.env import RoboHorizonEnv
from robohorizon_nodes.train.collect import Collector
from robohorizon_nodes.train.rewards import step_rewards


def open_collector(task: str, sim_cfg, encoder, policy, program, recognize_cfg, max_steps: int) -> Collector:
    """A Collector on a fresh env of ``task``; the caller closes ``collector.env``."""
    env = RoboHorizonEnv(task, dataclasses.replace(sim_cfg, resolution=encoder.resolution))
    act_encoder = getattr(policy, "front_encoder", None) or encoder
    return Collector(env, act_encoder, policy, rewards=step_rewards(program, recognize_cfg),
                     max_steps=max_steps)
