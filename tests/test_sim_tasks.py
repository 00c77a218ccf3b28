"""The task suite: specs, the registry, expert success on a few seeds, and the episodes the expert records."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from robohorizon_nodes.sense.keyframes import discover_keyframes
from robohorizon_nodes.sim.env import rollout_expert, run_expert_headless
from robohorizon_nodes.sim.scene import Scene
from robohorizon_nodes.sim.task_spec import Stage, TaskSpec, completed_stages
from robohorizon_nodes.sim.tasks import TASKS, make_task

SHORT_TASKS = ("phone_on_base", "take_umbrella_out_of_stand", "put_rubbish_in_bin", "stack_wine")


@pytest.fixture(scope="module")
def scene():
    with Scene() as s:
        yield s


@pytest.fixture(scope="module")
def episodes(scene):
    return {name: rollout_expert(scene, name, seed=11) for name in SHORT_TASKS}


def test_registry_holds_the_four_short_tasks_with_paper_horizon_two():
    for name in SHORT_TASKS:
        spec = TASKS[name].spec
        assert spec.name == name and spec.horizon == 2 == len(spec.stages)
        assert len(spec.descriptions) >= 3 and spec.success_text
    with pytest.raises(KeyError, match="unknown task"):
        make_task("make_coffee")


def test_spec_rejects_a_stage_predicate_missing_from_the_interface():
    with pytest.raises(ValueError, match="not in state_interface"):
        TaskSpec(name="t", horizon=1, descriptions=("d",), objects=(), conditions=(), success_text="s",
                 stages=(Stage("a", "a", done_when=("grasped.x",)),), max_steps=10,
                 state_interface=(("gripper.x", "m", "x"),))


def test_completed_stages_counts_the_last_done_stage():
    spec = TASKS["phone_on_base"].spec
    state = {n: 0.0 for n in spec.state_names}
    assert completed_stages(spec, state) == 0
    assert completed_stages(spec, {**state, "grasped.phone": 1.0}) == 1
    # a later stage done counts the earlier ones as done too
    assert completed_stages(spec, {**state, "on.phone.base": 1.0}) == 2


@pytest.mark.parametrize("name", SHORT_TASKS)
def test_expert_succeeds_on_several_seeds(scene, name):
    for seed in (100, 101, 102):
        success, steps = run_expert_headless(scene, name, seed)
        assert success, f"{name} expert failed on seed {seed} after {steps} steps"
        assert steps < TASKS[name].spec.max_steps


@pytest.mark.parametrize("name", SHORT_TASKS)
def test_expert_episode_is_valid_and_reaches_every_stage(episodes, name):
    ep = episodes[name]
    ep.validate()
    spec = TASKS[name].spec
    assert ep.succeeded and ep.task == name and ep.description in spec.descriptions
    assert ep.state_names == spec.state_names
    assert ep.images.shape[1:] == (4, 64, 64, 3)
    assert np.all(np.diff(ep.stage) >= 0), "stage column must be monotone"
    assert ep.stage[0] == 0 and ep.stage[-1] == spec.horizon
    assert np.all(np.abs(ep.action[:-1, :3]) <= 0.02 + 1e-7) and np.all(ep.action[-1] == 0)
    assert set(np.unique(ep.action[:, 3])) <= {0.0, 1.0}
    # the recorded gripper column follows the commanded gripper one step later
    assert np.array_equal(ep.gripper_open[1:], ep.action[:-1, 3])


@pytest.mark.parametrize("name", SHORT_TASKS)
def test_expert_stops_are_found_by_keyframe_discovery(episodes, name):
    ep = episodes[name]
    keyframes = discover_keyframes(ep.joint_vel, ep.gripper_open)
    changes = list(np.flatnonzero(np.diff(ep.gripper_open) != 0) + 1)
    assert set(changes) <= set(keyframes)
    # each stage completion lies within a few steps of a keyframe (the expert stops there)
    for k in range(1, ep.stage.max() + 1):
        t = int(np.argmax(ep.stage >= k))
        assert min(abs(t - kf) for kf in keyframes) <= 6, (name, k, t, keyframes)
    # the arm is at rest on the last frame
    assert np.abs(ep.joint_vel[-1, :7]).max() < 0.1


def test_grasp_predicate_needs_both_fingers_on_the_object(scene, monkeypatch):
    scene.reset("phone_on_base", 0, render=False)
    for _ in range(8):  # close the gripper on nothing
        obs = scene.step([0.0, 0.0, 0.0, 0.0], render=False)
    assert obs.task_state["grasped.phone"] == 0.0 and obs.stage == 0
    # The expert's real grasp: both fingers touch the phone; with either contact taken away it is no grasp.
    scene.reset("phone_on_base", 0, render=False)
    task = scene.task
    for action in task.expert(scene):
        obs = scene.step(action, render=False)
        if obs.task_state["grasped.phone"] == 1.0:
            break
    phone = task.bodies["phone"]
    assert obs.task_state["grasped.phone"] == 1.0 and scene.robot.touching(phone) == (True, True)
    assert task.grasped(scene, "phone")
    for one_finger in ((True, False), (False, True)):
        monkeypatch.setattr(scene.robot, "touching", lambda body, contacts=one_finger: contacts)
        assert not task.grasped(scene, "phone"), one_finger


def test_task_state_follows_the_interface_naming(episodes):
    for name, ep in episodes.items():
        spec = TASKS[name].spec
        for obj in spec.objects:
            for suffix in ("x", "y", "z", "yaw_rad"):
                assert f"{obj}.{suffix}" in ep.state_names
        for pred in (p for s in spec.stages for p in s.done_when):
            assert set(np.unique(ep.state_column(pred))) <= {0.0, 1.0}
        assert {"gripper.x", "gripper.y", "gripper.z", "gripper.opening_m", "gripper.open"} <= set(ep.state_names)
        assert dataclasses.is_dataclass(spec)
