"""The offline plan compiler's programs pass the gate on real expert demos of every registered task, and count
stages exactly as the simulator's ground truth does."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from robohorizon_nodes.recognize.compiler import compile_plan, compile_reward_program
from robohorizon_nodes.recognize.config import RecognizeConfig
from robohorizon_nodes.recognize.gate import DemoTrace, RewardProgramGate
from robohorizon_nodes.recognize.label import generate_offline, label_episode
from robohorizon_nodes.sim.task_spec import Stage, TaskSpec
from tests.recognize_demos import expert_demos, registered_tasks, task_spec


@pytest.mark.parametrize("task", registered_tasks())
def test_plan_compiler_program_passes_the_gate_on_expert_demos(task):
    demos = expert_demos(task)
    assert all(d.succeeded for d in demos), "the expert must succeed for its demos to gate anything"
    result = generate_offline(task, demos, RecognizeConfig())
    assert result.ok, result.report.dumps()
    assert result.report.accepted_attempt == 1
    for summary in result.report.attempts[-1].demos:
        assert summary["stage_agreement"] == 1.0, summary   # same stage rule as the episode's stage column
        assert summary["final_stage"] == len(task_spec(task).stages)


@pytest.mark.parametrize("task", registered_tasks())
def test_finishing_a_stage_always_raises_the_reward(task):
    program = generate_offline(task, expert_demos(task), RecognizeConfig()).program
    for demo in expert_demos(task):
        rewards, stages = label_episode(demo, program, RecognizeConfig())
        assert rewards.dtype == np.float32 and stages.dtype == np.int16 and len(rewards) == len(demo)
        # The episode's stage column is "completed so far"; a stateless program may dip while an object falls.
        np.testing.assert_array_equal(np.maximum.accumulate(stages), demo.stage)
        steps = np.flatnonzero(np.diff(stages) > 0) + 1
        assert len(steps) >= 1
        assert (rewards[steps] > rewards[steps - 1]).all()


@pytest.mark.parametrize("task", ["phone_on_base", "take_shoes_out_of_box"])
def test_configured_stage_bonus_is_paid_per_completed_stage(task):
    demo = expert_demos(task)[0]
    labels = {}
    for bonus in (5.0, 8.0):
        cfg = dataclasses.replace(RecognizeConfig(), stage_bonus=bonus)
        labels[bonus] = label_episode(demo, compile_reward_program(task_spec(task), cfg), cfg)
        rewards, stages = labels[bonus]
        stepwise = rewards - bonus * stages                   # the shaping term of the stage in progress
        assert (stepwise >= -1e-5).all() and (stepwise <= 1.0 + 1e-5).all(), bonus
    np.testing.assert_array_equal(labels[5.0][1], labels[8.0][1])
    np.testing.assert_allclose(labels[8.0][0] - labels[5.0][0], 3.0 * labels[5.0][1], atol=1e-5)
    assert labels[5.0][1].max() == len(task_spec(task).stages)


def test_configured_reach_and_joint_scales_shape_the_stepwise_reward():
    spec = _lid_spec()
    col = {n: i for i, n in enumerate(spec.state_names)}
    values = np.zeros((3, len(spec.state_names)))
    values[:, col["handle.x"]] = 0.2                         # gripper 0.2 m from the handle, in stage 1
    values[:, col["lid.q"]] = [0.0, 0.57, 1.07]              # 1.57, 1.0, 0.5 rad from the lid's target
    traces = [(spec.state_names, values)]

    def stepwise(**fields):
        from robohorizon_nodes.recognize.sandbox import run_reward_program

        cfg = dataclasses.replace(RecognizeConfig(), **fields)
        result = run_reward_program(compile_reward_program(spec, cfg), traces, cpu_seconds=2, memory_mb=512,
                                    timeout_s=10.0)
        assert result.ok, result.error
        return result.rewards[0]

    lid_error = np.array([1.57, 1.0, 0.5])
    for reach, joint in ((0.25, 0.5), (0.1, 0.5), (0.25, 2.0)):
        expected = (np.exp(-0.2 / reach) + np.exp(-lid_error / joint)) / 2     # stage 1's two terms, averaged
        np.testing.assert_allclose(stepwise(reach_scale_m=reach, joint_scale=joint), expected, rtol=1e-9)


def test_plan_lists_every_stage_in_order():
    spec = task_spec("phone_on_base")
    lines = compile_plan(spec).splitlines()
    for i, stage in enumerate(spec.stages, 1):
        assert lines[i].startswith(f"{i}. {stage.name}:")


def _lid_spec() -> TaskSpec:
    interface = tuple((f"{e}.{a}", "m", e) for e in ("gripper", "handle", "shoe") for a in "xyz") + (
        ("lid.q", "rad", "lid hinge angle"), ("open.box", "0/1", "lid open"),
        ("grasped.shoe", "0/1", "shoe held"), ("lifted.shoe", "0/1", "shoe lifted"))
    return TaskSpec(
        name="open_box_and_lift", horizon=3, descriptions=("open the box and lift the shoe",),
        objects=("box", "shoe"), conditions=("The box is open when the lid is at 90 degrees.",),
        success_text="The shoe is lifted.",
        stages=(Stage("open_lid", "open the lid", ("open.box",), reach=("gripper", "handle"),
                      joint_target=("lid.q", 1.57)),
                Stage("grasp_shoe", "grasp the shoe", ("grasped.shoe",), reach=("gripper", "shoe")),
                Stage("lift_shoe", "lift the shoe", ("lifted.shoe",))),
        max_steps=100, state_interface=interface)


def test_joint_target_and_unshaped_stages_compile_to_a_gated_program():
    spec = _lid_spec()
    source = compile_reward_program(spec)
    assert 'state["lid.q"]' in source
    t = 40
    values = np.zeros((t, len(spec.state_names)))
    col = {n: i for i, n in enumerate(spec.state_names)}
    values[:, col["lid.q"]] = np.linspace(0.0, 1.6, t)
    values[10:, col["open.box"]] = 1.0
    values[20:, col["grasped.shoe"]] = 1.0
    values[30:, col["lifted.shoe"]] = 1.0
    truth = np.array([3 if i >= 30 else 2 if i >= 20 else 1 if i >= 10 else 0 for i in range(t)])
    demo = DemoTrace(spec.state_names, values, True, truth, "synthetic")
    verdict = RewardProgramGate.for_task(spec, [demo]).check(source)
    assert verdict.accepted, verdict.reason
    np.testing.assert_array_equal(verdict.stages[0], truth)
    # The lid term shapes stage 1: the reward grows while the lid opens, before any stage is done.
    assert verdict.rewards[0][9] > verdict.rewards[0][0]


def test_compiler_refuses_a_reach_entity_without_a_position():
    spec = _lid_spec()
    bad = TaskSpec(**{**spec.__dict__, "stages": (Stage("x", "x", ("open.box",), reach=("gripper", "moon")),
                                                   *spec.stages[1:])})
    with pytest.raises(ValueError, match="moon"):
        compile_reward_program(bad)


def test_labelling_with_a_program_that_fails_says_why():
    from robohorizon_nodes.recognize.label import RewardProgramError

    demo = expert_demos("phone_on_base")[0]
    with pytest.raises(RewardProgramError, match="ZeroDivisionError at trace 0, step 0"):
        label_episode(demo, "def reward(state):\n    return 1.0 / 0, 0\n", RecognizeConfig())


def test_gated_offline_program_refuses_when_the_demos_contradict_the_spec():
    from robohorizon_nodes.recognize.label import RewardProgramError, gated_offline_program

    demo = expert_demos("phone_on_base")[0]
    stuck = DemoTrace(demo.state_names, demo.state[:5], True, demo.stage[:5], "cut short but marked a success")
    with pytest.raises(RewardProgramError, match="did not pass the gate .*expected 2"):
        gated_offline_program("phone_on_base", demos=[stuck], cfg=RecognizeConfig())
