"""The expert demos a graph run starts from (start_graph.sh, before any node starts), as `robohorizon train` does.

    store = prepare_demo_store("phone_on_base", demos=None, run_dir=run, resolution=64, num_demos=3)

``demos`` given: that episode store; if any of its ``task`` episodes carries no reward labels, the run's gated
reward program (kept in RUN/reward_program.py, train/rewards.run_reward_program) labels the store in place (what
`robohorizon reward --task T --demos DIR` does). ``demos`` None: ``num_demos`` scripted-expert demos are generated
into RUN/demos at ``resolution`` (or reused when a previous start already made them), then labelled. The
replay_node fills its demo pool from the returned store (it refuses an unlabelled one).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

from robohorizon_nodes.config import load_section


def prepare_demo_store(task: str, demos: Path | None, run_dir: Path, resolution: int, num_demos: int,
                       printer: Callable[[str], None] = print) -> Path:
    from robohorizon_nodes.train import demos as demo_io  # noqa: PLC0415  (sim and torch only when a run starts)
    from robohorizon_nodes.train.rewards import run_reward_program  # noqa: PLC0415

    if demos is None:
        demos = run_dir / "demos"
        if not (demos / "meta" / "info.json").is_file() or not _has_task(demos, task):
            printer(f"[demos] generating {num_demos} expert demos of {task} at {resolution} px into {demos}")
            demo_io.generate_demos(task, num_demos, demos, resolution, printer=printer)
    states = demo_io.load_demo_store(demos, task, with_images=False)     # ValueError: no episode of task
    unlabelled = sum(ep.reward_labels is None for ep in states)
    if unlabelled:
        printer(f"[demos] {unlabelled} of {len(states)} {task} demos in {demos} have no reward labels: labelling "
                f"them with the run's gated reward program ({run_dir / 'reward_program.py'})")
        recognize_cfg = load_section("recognize")
        program = run_reward_program(task, states, run_dir, recognize_cfg)
        demo_io.label_store(demos, task, program, recognize_cfg)
    printer(f"[demos] {len(states)} labelled {task} demos in {demos}")
    return demos


def _has_task(demos: Path, task: str) -> bool:
    from robohorizon_nodes.data.episode_store import EpisodeStore  # noqa: PLC0415

    return bool(EpisodeStore(demos, create=False).indices_of(task))
