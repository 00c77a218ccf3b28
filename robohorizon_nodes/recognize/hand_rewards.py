"""Reward programs not written by an LLM: ``manual`` (by hand, per task) and ``sparse`` (success only).

    backend = HandWrittenRewardBackend(spec, "manual")     # answers Stage 2 with config/rewards/manual/<task>.py
    RewardService(cfg, backend).generate(spec, demos)      # the same gate as every LLM program

``manual`` is the paper's "w/o LLM" ablation and the reward of its SPA-driven baselines (MV-MWM, MWM, ...): one
program per task in ``config/rewards/manual/`` written in MV-MWM's style (that folder's README says how).
``sparse`` pays 1 when every success predicate of the task holds (the simulator's ``success_when``), else 0; its
``completed_stages`` follow the task spec's stage rule, as the contract asks. Both come through the service as a
deterministic backend, so they are gated on the expert demos like any other program.
"""

from __future__ import annotations

from typing import Any, Sequence

from robohorizon_nodes.config import CONFIG_DIR
from robohorizon_nodes.recognize.compiler import compile_plan, completed_stages_lines

MANUAL_DIR = CONFIG_DIR / "rewards" / "manual"
HAND_WRITTEN_VARIANTS = ("manual", "sparse")


def manual_reward_source(task: str) -> str:
    """The hand-written program of ``task`` (ValueError naming the file when there is none)."""
    path = MANUAL_DIR / f"{task}.py"
    if not path.is_file():
        raise ValueError(f"reward_variant manual: no hand-written reward for task {task!r} ({path} is missing)")
    return path.read_text()


def success_terms(task: str) -> list[str]:
    """Program expressions that all hold exactly when the simulator calls ``task`` a success."""
    from robohorizon_nodes.sim.tasks import make_task  # noqa: PLC0415

    sim_task = make_task(task)
    if sim_task.success_when:
        return [f'state.flag("{p}")' for p in sim_task.success_when]
    if task == "empty_container":      # success() overridden: every item in the small container, below its rim
        from robohorizon_nodes.sim.tasks.empty_container import ITEMS, SMALL_WALL_HEIGHT_M  # noqa: PLC0415

        return [t for item in ITEMS for t in (
            f'state.flag("in.{item}.small_container")',
            f'state["{item}.z"] < state["small_container.z"] + {float(SMALL_WALL_HEIGHT_M)!r}')]
    raise ValueError(f"reward_variant sparse: task {task!r} defines success() without success_when; "
                     "add its terms to hand_rewards.success_terms")


def sparse_reward_source(spec: Any) -> str:
    """``reward(state)``: 1.0 on success, else 0.0; ``completed_stages`` by the spec's stage rule."""
    terms = " and ".join(success_terms(spec.name))
    return "\n".join([
        f'"""Sparse reward for {spec.name}: 1 when the task succeeds, else 0 (no shaping, no stage bonus)."""',
        "", "", "def reward(state):", *completed_stages_lines(spec),
        f"    success = {terms}",
        "    return (1.0 if success else 0.0), completed_stages", ""])


class HandWrittenRewardBackend:
    """Answers Stage 1 with the compiled plan (for the record) and Stage 2 with the hand-written program."""

    deterministic = True

    def __init__(self, spec: Any, variant: str):
        if variant not in HAND_WRITTEN_VARIANTS:
            raise ValueError(f"variant must be one of {HAND_WRITTEN_VARIANTS}, got {variant!r}")
        self.spec, self.variant = spec, variant
        self.name, self.model = variant, f"{variant}-reward"

    def complete(self, purpose: str, messages: Sequence[dict]) -> str:
        if purpose == "plan":
            return compile_plan(self.spec)
        if purpose == "reward":
            source = (manual_reward_source(self.spec.name) if self.variant == "manual"
                      else sparse_reward_source(self.spec))
            return "```python\n" + source + "```\n"
        raise ValueError(f"purpose must be plan or reward, got {purpose!r}")
