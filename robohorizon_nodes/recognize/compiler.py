"""The offline plan compiler: a task spec's stages -> the Stage-1 plan text and a Stage-2 reward program.

It writes the same kind of staged dense reward an LLM is asked for (paper Appendix, "Generated Rewards"),
deterministically and without a network, so the project runs with no key. For the stage in progress it pays a
*stepwise* reward in [0, 1] that grows as the stage's ``reach`` pair gets closer (``exp(-d / reach_scale_m)``)
and as its ``joint_target`` is approached (``exp(-|q - q*| / joint_scale)``); each completed stage adds a
*staged* reward ``stage_bonus`` (> 1, so finishing a stage always pays more than any shaping).

Completed stages follow the task spec's rule: stage k is done when one of its predicates holds or a later stage
is done, so the count is that of :func:`robohorizon_nodes.sim.task_spec.completed_stages`.
The program it emits obeys :mod:`robohorizon_nodes.recognize.contract` and goes through the same gate.
"""

from __future__ import annotations

from typing import Any

from robohorizon_nodes.recognize import contract
from robohorizon_nodes.config import loaded_unless_given
from robohorizon_nodes.recognize.config import RecognizeConfig
from robohorizon_nodes.recognize.prompts import task_title


def compile_plan(spec: Any) -> str:
    """Stage-1 text in the paper's format: a numbered motion description, one stage per line."""
    lines = ["[Motion Description for the Task]"]
    for i, stage in enumerate(spec.stages, 1):
        done = " or ".join(stage.done_when)
        lines.append(f"{i}. {stage.name}: {stage.description.rstrip('.')}. Confirm {done}.")
    lines.append(f"Task completion: {spec.success_text}")
    return "\n".join(lines) + "\n"


def _stepwise_terms(stage: Any, entities: set[str]) -> list[str]:
    terms = []
    if stage.reach is not None:
        a, b = stage.reach
        for entity in (a, b):
            if entity not in entities:
                raise ValueError(f"stage {stage.name!r}: reach entity {entity!r} has no .x/.y/.z in the interface")
        terms.append(f'math.exp(-float(np.linalg.norm(state.pos("{a}") - state.pos("{b}"))) / REACH_SCALE_M)')
    if stage.joint_target is not None:
        joint, target = stage.joint_target
        terms.append(f'math.exp(-abs(state["{joint}"] - {float(target)!r}) / JOINT_SCALE)')
    return terms


def completed_stages_lines(spec: Any) -> list[str]:
    """Body lines (4-space indent) of a reward program that set ``completed_stages`` by the task spec's rule."""
    names = set(spec.state_names)
    n = len(spec.stages)
    out = ["    # A stage is done when one of its predicates holds or a later stage is done (plan order)."]
    for k in range(n, 0, -1):
        stage = spec.stages[k - 1]
        for p in stage.done_when:
            if p not in names:
                raise ValueError(f"stage {stage.name!r}: predicate {p!r} is not in the task-state interface")
        flags = " or ".join(f'state.flag("{p}")' for p in stage.done_when)
        later = f" or done_{k + 1}" if k < n else ""
        out.append(f"    done_{k} = {flags}{later}")
    out.append("    completed_stages = 0")
    for k in range(1, n + 1):
        out += [f"    if done_{k}:", f"        completed_stages = {k}"]
    return out


def compile_reward_program(spec: Any, cfg: RecognizeConfig | None = None) -> str:
    """Source of ``reward(state) -> (reward, completed_stages)`` for ``spec`` (see the module docstring)."""
    cfg = loaded_unless_given("recognize", cfg)
    entities = set(contract.position_entities(spec.state_names))
    out = [
        f'"""Staged dense reward for "{task_title(spec)}", written by the offline plan compiler.',
        "",
        *(f"Stage {i}: {s.name} (done when {' or '.join(s.done_when)})." for i, s in enumerate(spec.stages, 1)),
        '"""',
        "",
        f"STAGE_BONUS = {float(cfg.stage_bonus)!r}",
        f"REACH_SCALE_M = {float(cfg.reach_scale_m)!r}",
        f"JOINT_SCALE = {float(cfg.joint_scale)!r}",
        "",
        "",
        "def reward(state):",
        *completed_stages_lines(spec),
        "    # Stepwise reward for the stage in progress: the closer, the greater (in [0, 1]).",
        "    stepwise = 1.0",
    ]
    for k, stage in enumerate(spec.stages):
        terms = _stepwise_terms(stage, entities)
        keyword = "if" if k == 0 else "elif"
        out.append(f"    {keyword} completed_stages == {k}:  # {stage.name}")
        if not terms:
            out.append("        stepwise = 0.0  # no distance or joint shapes this stage")
        elif len(terms) == 1:
            out.append(f"        stepwise = {terms[0]}")
        else:
            out.append("        stepwise = (" + "\n                    + ".join(terms) + f") / {len(terms)}.0")
    out += ["    # Staged reward: a large bonus per completed stage.",
            "    total_reward = STAGE_BONUS * completed_stages + stepwise",
            "    return float(total_reward), completed_stages", ""]
    return "\n".join(out)
