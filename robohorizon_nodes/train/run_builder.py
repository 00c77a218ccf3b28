"""One one-process training run assembled from its task, agent kind, agent variant and run directory, each config
section loaded once, so the CLI (cli/train.py) handles arguments and messages only and a test or a notebook can
build the same run:

    parts = build_run("phone_on_base", "dreamer", variant, train_cfg, out, mae_dir, demos_dir, program, print)
    try:
        parts.loop.restore()                    # --resume
        outcome = parts.loop.run(stop)
    finally:
        parts.close()

The pieces: the frozen front encoder (``mae``: a pretraining run or ``random:<seed>``), the seeds checked disjoint
(held-out evaluation vs demos vs online episodes), the agent kind's learner and policy (train/agent_kinds.py), the
replay with the demo pool filled (train/session.py, train/demos.py), the Collector (train/run_collector.py), the
metrics log and the TrainLoop.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Callable

from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.episode import check_online_encoder_views
from robohorizon_nodes.sense.front_encoder import FrontEncoder
from robohorizon_nodes.train import demos as demo_io
from robohorizon_nodes.train import session
from robohorizon_nodes.train.agent_kinds import AgentKind, agent_kind
from robohorizon_nodes.train.collect import Collector
from robohorizon_nodes.train.config import TrainConfig
from robohorizon_nodes.train.evaluate import check_disjoint, eval_seeds
from robohorizon_nodes.train.loop import TrainLoop
from robohorizon_nodes.train.metrics import MetricsLog
from robohorizon_nodes.train.run_collector import open_collector


@dataclasses.dataclass
class RunParts:
    kind: AgentKind
    encoder: FrontEncoder
    replay: object
    learner: object
    policy: object
    collector: Collector
    metrics: MetricsLog
    loop: TrainLoop

    def close(self) -> None:
        self.metrics.close()
        self.collector.env.close()


def build_run(task: str, agent: str, variant, cfg: TrainConfig, out: Path, mae: str | Path, demos: Path, program,
              printer: Callable[[str], None]) -> RunParts:
    """ValueError for a bad input (seeds that overlap, an encoder the agent cannot use, a demo store without labels)."""
    encoder = FrontEncoder.from_spec(mae, views=cfg.policy_views)
    demo_states = demo_io.load_demo_store(demos, task, with_images=False)
    # online episode i starts from train_seed_base + i, and a run of cfg.steps env steps starts at most steps + 1
    check_disjoint(eval_seeds(cfg.eval_seed_base, cfg.final_eval_episodes), [d.seed for d in demo_states],
                   range(cfg.train_seed_base, cfg.train_seed_base + cfg.steps + 2))
    recognize_cfg = variant.section("recognize")
    printer(f"[inputs] agent config {variant.name} ({variant.description}); {len(demo_states)} demos from {demos}; "
            f"encoder {mae} (features {encoder.feat_shape}, {encoder.resolution} px); {recognize_cfg.reward_variant} "
            f"reward program sha256 {program.sha256[:12]} ({Path(out) / 'reward_program.py'})")
    sim_cfg = load_section("sim", preset="cpu", overrides={"resolution": encoder.resolution})
    kind = agent_kind(agent)
    learner_cfg = kind.config(cfg, variant.section_overrides("agent"), variant.section_overrides("bc"))
    serving = kind.replay_serving(learner_cfg)
    check_online_encoder_views(encoder.views, bool(serving.get("serve_frames")))
    replay = session.open_replay(Path(out) / "replay", cfg, encoder, sim_cfg.max_delta_m,
                                 variant.section_overrides("replay"), **serving)
    demo_io.fill_demo_pool(replay, demos, task, program, recognize_cfg, printer=printer)
    learner, policy = kind.build(cfg, learner_cfg, encoder.feat_shape, sim_cfg.max_delta_m,
                                 mae=getattr(encoder, "model", None))
    collector = open_collector(task, sim_cfg, encoder, policy, program, recognize_cfg, cfg.max_episode_steps)
    metrics = MetricsLog(out)
    loop = TrainLoop(cfg, out, collector, learner, policy, replay, metrics, agent=agent, printer=printer,
                     batch_shape=kind.batch_shape(learner_cfg))
    return RunParts(kind, encoder, replay, learner, policy, collector, metrics, loop)
