"""The paper's own "Generated Rewards" for take_shoes_out_of_box (Appendix, Stage 2), written against our
task-state interface, goes through the gate on real expert demos: with a naive stage count (how many
predicates hold) it is rejected with the reason an LLM needs, and with the plan-order count it passes."""

from __future__ import annotations

import pytest

from robohorizon_nodes.recognize.gate import RewardProgramGate
from tests.recognize_demos import expert_demos, registered_tasks, task_spec

TASK = "take_shoes_out_of_box"

PAPER_REWARD = '''
def shoe_reward(state, shoe, grasped, in_place):
    shoe_to_box = float(np.linalg.norm(state.pos(shoe) - state.pos("box")))
    if in_place:
        return 4.0
    if grasped:
        return 1.0 + 1.0 - np.exp(-shoe_to_box)
    return float(np.exp(-np.linalg.norm(state.pos("gripper") - state.pos(shoe))))


def reward(state):
    rewards = []
    total_reward = 0.0
    box_opened = state.flag("open.box")
    if not box_opened:
        box_open_reward = 2.0 * np.exp(-np.abs(state["lid.q"] - np.pi / 2))
        total_reward += box_open_reward
        rewards.append(f"Box open reward: {box_open_reward}")
    else:
        total_reward += 5.0
        rewards.append("Box opened reward: 5.0")
    shoe1_grasped = state.flag("grasped.shoe1")
    shoe1_in_place = state.flag("on.shoe1.table")
    shoe2_grasped = state.flag("grasped.shoe2")
    shoe2_in_place = state.flag("on.shoe2.table")
    total_reward += shoe_reward(state, "shoe1", shoe1_grasped, shoe1_in_place)
    total_reward += shoe_reward(state, "shoe2", shoe2_grasped, shoe2_in_place)
    STAGE_COUNT
    return float(total_reward), completed_stages
'''
NAIVE_COUNT = ("completed_stages = int(box_opened) + int(shoe1_grasped) + int(shoe1_in_place) + "
               "int(shoe2_grasped) + int(shoe2_in_place)")
PLAN_ORDER_COUNT = """completed_stages = 0
    done = [box_opened, shoe1_grasped, shoe1_in_place, shoe2_grasped, shoe2_in_place]
    for k in range(5):
        if done[k]:
            completed_stages = k + 1"""


@pytest.fixture(scope="module")
def gate():
    if TASK not in registered_tasks():
        pytest.skip(f"{TASK} is not registered yet")
    return RewardProgramGate.for_task(task_spec(TASK), expert_demos(TASK))


def test_naive_stage_count_is_rejected_because_a_grasp_ends_when_the_shoe_is_placed(gate):
    verdict = gate.check(PAPER_REWARD.replace("STAGE_COUNT", NAIVE_COUNT))
    assert not verdict.accepted and verdict.check == "demos"
    # The count falls when the placed shoe is released (grasped goes 1 -> 0): the episode ends short of 5.
    assert "completed_stages is 3, expected 5" in verdict.reason or "drops" in verdict.reason, verdict.reason


def test_papers_reward_with_plan_order_stage_count_passes_and_rises(gate):
    verdict = gate.check(PAPER_REWARD.replace("STAGE_COUNT", PLAN_ORDER_COUNT))
    assert verdict.accepted, verdict.reason
    for summary in verdict.demos:
        assert summary["final_stage"] == 5 and summary["stage_agreement"] == 1.0
        assert summary["reward_last"] > summary["reward_first"] + 5.0
