"""A staged reward program without its stage bonuses (paper §4, "SPA-driven baselines with LLM-generated stepwise
rewards": the stepwise reward of RoboHorizon's Recognize stage, no staged reward per completed stage).

    source = without_stage_bonus(staged_source)   # reward'(s) = reward(s) - STAGE_BONUS * completed_stages(s)

The staged program must name its per-stage bonus as a top-level number ``STAGE_BONUS`` (the plan compiler's
programs do); a program that writes its bonuses inline cannot be split, and is refused with that reason. The
result is still a contract program: its ``reward`` calls the original, renamed ``reward_with_stage_bonus``.
"""

from __future__ import annotations

import ast

BONUS_NAME = "STAGE_BONUS"
STAGED_NAME = "reward_with_stage_bonus"


def stage_bonus_of(source: str) -> float:
    """The program's top-level ``STAGE_BONUS`` (ValueError when it has none)."""
    for node in ast.parse(source).body:
        if (isinstance(node, ast.Assign) and len(node.targets) == 1 and isinstance(node.targets[0], ast.Name)
                and node.targets[0].id == BONUS_NAME and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, (int, float)) and not isinstance(node.value.value, bool)):
            return float(node.value.value)
    raise ValueError(f"reward_variant stepwise: the program defines no top-level number {BONUS_NAME}, so its stage "
                     "bonuses cannot be told from its stepwise reward (the plan compiler's programs define it)")


def without_stage_bonus(source: str) -> str:
    """``source`` with ``reward`` renamed and a new ``reward`` returning the stepwise part alone."""
    stage_bonus_of(source)
    tree = ast.parse(source)
    defs = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "reward"]
    if len(defs) != 1 or any(isinstance(n, ast.FunctionDef) and n.name == STAGED_NAME for n in tree.body):
        raise ValueError(f"reward_variant stepwise: expected one top-level def reward and none named {STAGED_NAME}")
    lines = source.splitlines()
    row = defs[0].lineno - 1
    if not lines[row].startswith("def reward("):
        raise ValueError(f"reward_variant stepwise: line {row + 1} should start with 'def reward(': {lines[row]!r}")
    lines[row] = f"def {STAGED_NAME}(" + lines[row][len("def reward("):]
    return "\n".join(lines + [
        "", "",
        "def reward(state):",
        "    # Stepwise reward only (paper §4, SPA-driven baselines): each completed stage's bonus taken off.",
        f"    total_reward, completed_stages = {STAGED_NAME}(state)",
        f"    return float(total_reward) - {BONUS_NAME} * completed_stages, completed_stages", ""])
