"""The ``train`` config section: the one-process loop's schedule, evaluation and checkpointing.

    cfg = load_section("train", preset="cpu", overrides={"steps": 300})

Defaults are MV-MWM's (../shared/design/MVMWM_DEFAULTS.md) unless a comment says otherwise; ``config/train.yaml``
holds the presets ``cpu`` (this 2-core machine), ``paper`` and ``tiny`` (tests).
"""

from __future__ import annotations

import dataclasses
from robohorizon_nodes.config import register_section, require
from robohorizon_nodes.data.episode import check_view_names
from robohorizon_nodes.device_spec import check_device_spec


@register_section("train")
@dataclasses.dataclass
class TrainConfig:
    steps: int = 302_000                 # total env steps of a run (MV-MWM: 302k per run)
    train_ratio: int = 16                # env steps per agent update (MV-MWM: one update every 16 env steps)
    pretrain_updates: int = 1_000        # agent updates on demos only before RL (MV-MWM: 1,000; no random prefill)
    eval_every: int = 10_000             # env steps between periodic evaluations (MV-MWM: every 1e4 env steps)
    eval_episodes: int = 24              # episodes per periodic evaluation (MV-MWM: 24, actor's mode)
    # the final evaluation (>= 50: 20 episodes cannot resolve < ~20 points); 0 = none in the trainer, for callers
    # that evaluate the checkpoint themselves (run.sh's `robohorizon eval`, the sweep) on the same seeds
    final_eval_episodes: int = 50
    eval_seed_base: int = 10_000         # our choice: eval seeds eval_seed_base + i, disjoint from demo seeds 0..N-1
    train_seed_base: int = 1_000_000     # our choice: online episode i starts from seed train_seed_base + i
    max_episode_steps: int = 0           # 0 = the task's own step limit (MV-MWM: the task's episode length)
    seed: int = 0                        # learner / policy initialisation
    checkpoint_every: int = 250          # our choice: agent updates between checkpoints (~5-10 min on the cpu preset)
    checkpoint_every_s: float = 600.0    # our choice: also checkpoint after this much wall time (slow updates on a
                                         # loaded machine: 100 updates took ~13 min at load 7)
    log_every_s: float = 5.0             # our choice: seconds between progress lines
    policy_sync_every: int = 1           # our choice: updates between copying the learner's weights to the actor
                                         # (one process: cheap, and the actor never lags)
    graph_publish_every: int = 10        # our choice: updates between the graph learner_node's PolicyWeights messages.
                                         # Measured (cpu agent preset, load ~8): a 9.2 MB blob, 30-50 ms to export
                                         # + 5-25 ms to publish in the learner, 10-50 ms to reach 2 subscribers, vs
                                         # ~1 s per update (FINDINGS): ~5% of learner time and 9 MB/s per actor at
                                         # every update, while actors swap only between episodes (~10-20 s); every
                                         # 10 updates: ~0.5%, about one version per episode. The graph learner
                                         # checkpoints before each publish (50 MB, ~0.2 s: ~1-2% more), so a
                                         # published version is never lost by a kill (nodes/learner_node.py)
    graph_eval: bool = False             # graph mode: run the eval pair (sim_eval + reward_eval + actor_eval, graph/
                                         # eval_rounds.py) for the periodic evaluations above. Off by default, measured
                                         # (benchmarks/graph_eval_cost.py, tiny agent, 40-step episodes, nice 15, load
                                         # ~11, 2026-12-15): in a round the pair costs what a training pair does (26.4
                                         # vs 26.5 ms CPU per env step), idle 6.6% of a core (its actor's 100 Hz tick).
                                         # At the cpu preset (5 x 200-step phone_on_base episodes every 2,000 env steps)
                                         # that is +50% of the training pairs' CPU, on 2 cores the learner needs
    threads: int = 1                     # torch CPU threads (FINDINGS: 1 thread next to a running simulator)
    device: str = "auto"                 # the learner's tensors (torch_device.py): auto = CUDA when present, else
                                         # CPU; policies that act stay on the CPU whatever this says
    num_demos: int = 50                  # demos generated when --demos is not given (MV-MWM: 50 per task)
    mae_preset: str = "cpu"              # sense preset for pretraining when --mae is not given
    mae_steps: int = 2_000               # pretraining steps then (the sense cpu preset's default)
    agent_preset: str = "cpu"            # preset of the `agent` section (plan engineer's) for --agent dreamer
    replay_preset: str = "cpu"           # preset of the `replay` section (replay engineer's)
    # BC-alone baseline (--agent bc): network and optimiser in the `bc` section (act/bc_agent.py: BCConfig),
    # its one-cycle schedule spans bc_updates.
    bc_preset: str = "cpu"               # preset of the `bc` section for --agent bc
    # BC updates of the baseline. Measured on phone_on_base (docs/train.md, 50 held-out seeds, two training seeds
    # each): 700 -> 18% / 34%, 2,500 -> 52% / 34%, 5,000 -> 42% / 46%; 2,500 gets the same success for half the CPU.
    # At 2,500 on two more 750-step encoders of the same settings: 28% / 48% and 44% / 48% (6 runs: mean 42%).
    bc_updates: int = 2_500
    bc_eval_every_updates: int = 1_000   # our choice: periodic evaluation of the BC baseline, in updates
    # Cameras the policy (and the world model) reads, each encoded alone by the frozen KMV-MAE, their token rows
    # stacked in this order. The paper controls from the front camera only, and that stays the default. Measured
    # for BC alone (docs/train.md, "demos that show corrections"; 50 held-out seeds, two training seeds each):
    # front + wrist 60% / 62% against front 22% / 22% on stack_wine, 72% / 68% against 26% / 16% on
    # put_rubbish_in_bin's 0.01 m DART demos, but 38% / 36% against 50% / 52% on phone_on_base -- a per-task
    # choice. The joint agent (run.sh's arm) on front + wrist: put_rubbish_in_bin's DART demos 66% / 54%, stack_wine
    # 38% / 40% at 1,000 demo-only updates, 56% / 66% at 2,500 (docs/train.md, "the joint agent reading the wrist
    # camera" and the two sections after it). put_item_in_drawer on front + wrist: BC alone opens the drawer in
    # 94% / 98% and succeeds in 22% / 16% (front: 76% / 60%, 4% / 2%), the joint agent at 2,500 updates 98% / 96%,
    # 12% / 20%. A frozen encoder only; in the graph the launcher hands it to the replay and actor nodes (their
    # policy_views parameter).
    policy_views: tuple[str, ...] = ("front",)

    def validate(self) -> None:
        require(self, ("steps", "pretrain_updates", "max_episode_steps", "bc_updates", "final_eval_episodes"),
                at_least=0)
        require(self, ("train_ratio", "eval_every", "eval_episodes", "checkpoint_every",
                       "policy_sync_every", "graph_publish_every", "num_demos", "mae_steps", "bc_eval_every_updates"),
                at_least=1)
        check_device_spec(self.device)
        self.policy_views = check_view_names(self.policy_views, "policy_views")
        if self.threads < 0:
            raise ValueError(f"threads must be >= 0 (0 = every core), got {self.threads}")
        if self.log_every_s <= 0 or self.checkpoint_every_s <= 0:
            raise ValueError("log_every_s and checkpoint_every_s must be positive")
        if self.eval_seed_base < 1_000 or self.train_seed_base < 1_000:
            raise ValueError("eval_seed_base and train_seed_base must be >= 1000 (demos use seeds 0..N-1)")
        if abs(self.eval_seed_base - self.train_seed_base) < 100_000:
            raise ValueError("eval_seed_base and train_seed_base must be >= 100000 apart (disjoint seed ranges)")
