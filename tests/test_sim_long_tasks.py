"""The long-horizon tasks (the six RLBench ones and the three FurnitureBench assembly analogues): the scripted
expert solves them, their stages complete one after another in the paper's order, seeds change the scene, the
articulated parts really move, and the expert's stops are keyframes. (The furniture tasks' screws:
tests/test_sim_furniture.py.)"""

from __future__ import annotations

import numpy as np
import pytest

from robohorizon_nodes.sense.keyframes import discover_keyframes
from robohorizon_nodes.sim.scene import Scene
from robohorizon_nodes.sim.task import Task
from robohorizon_nodes.sim.task_spec import completed_stages
from robohorizon_nodes.sim.tasks import TASKS, make_task

# task -> paper horizon (Appendix "RLBench Tasks")
LONG_TASKS = {
    "take_shoes_out_of_box": 5,
    "put_shoes_in_box": 5,
    "empty_container": 6,
    "put_books_on_bookshelf": 4,
    "put_item_in_drawer": 4,
    "slide_cabinet_open_and_place_cups": 5,
    # Appendix "FurnitureBench Tasks"
    "lamp": 7,
    "round_table": 8,
    "cabinet": 11,
}
# articulated joint -> (value at the start, value the expert must reach)
JOINTS = {
    "take_shoes_out_of_box": ("lid.q", 0.0, 1.40),
    "put_shoes_in_box": ("lid.q", 0.0, 1.40),
    "put_item_in_drawer": ("middle_drawer.q", 0.0, 0.12),
    "slide_cabinet_open_and_place_cups": ("left_door.q", 0.0, 0.17),
}
SEEDS = (3, 42)


@pytest.fixture(scope="module")
def scene():
    with Scene() as s:
        yield s


def _rollout(scene, name: str | Task, seed: int) -> dict:
    """Run the whole expert plan headless (like ``sim.env.rollout_expert``) of a task (a name or a Task); keep
    per-step task state, joint velocities and the commanded gripper."""
    task = make_task(name) if isinstance(name, str) else name
    obs = scene.reset(task, seed, render=False)
    states, joint_vel, gripper = [obs.task_state], [obs.joint_vel], [float(obs.gripper_open)]
    for action in task.expert(scene):
        obs = scene.step(action, render=False)
        states.append(obs.task_state)
        joint_vel.append(obs.joint_vel)
        gripper.append(float(obs.gripper_open))
        if scene.step_id >= scene.max_steps:
            break
    return {"task": task, "states": states, "success": obs.success, "steps": obs.step_id,
            "joint_vel": np.array(joint_vel), "gripper": np.array(gripper)}


@pytest.fixture(scope="module")
def rollouts(scene):
    return {(name, seed): _rollout(scene, name, seed) for name in LONG_TASKS for seed in SEEDS}


def test_registry_holds_the_long_tasks_with_paper_horizons():
    for name, horizon in LONG_TASKS.items():
        spec = TASKS[name].spec
        assert spec.name == name and spec.horizon == horizon == len(spec.stages)
        assert len(spec.descriptions) >= 3 and len(spec.conditions) >= 2 and spec.success_text


@pytest.mark.parametrize("name", LONG_TASKS)
def test_expert_succeeds_within_the_step_limit(rollouts, name):
    for seed in SEEDS:
        run = rollouts[(name, seed)]
        assert run["success"], f"{name} expert failed on seed {seed} after {run['steps']} steps"
        assert run["steps"] < TASKS[name].spec.max_steps


@pytest.mark.parametrize("name", LONG_TASKS)
def test_stages_complete_one_after_another_in_order(rollouts, name):
    for seed in SEEDS:
        run = rollouts[(name, seed)]
        spec = run["task"].spec
        counts = [completed_stages(spec, s) for s in run["states"]]
        changes = [b for a, b in zip(counts, counts[1:]) if b != a]
        # Every stage is reached, none is skipped and none is undone (judged from each step's state alone).
        assert counts[0] == 0
        assert changes == list(range(1, spec.horizon + 1)), f"{name} seed {seed}: stage counts went {changes}"


@pytest.mark.parametrize("name", LONG_TASKS)
def test_seeds_give_different_initial_states(scene, name):
    first = [scene.reset(make_task(name), seed, render=False).task_state for seed in (0, 1)]
    moved = [k for k in first[0] if k.split(".")[-1] in ("x", "y") and abs(first[0][k] - first[1][k]) > 0.005]
    assert len(moved) >= 4, f"{name}: seeds 0 and 1 differ only in {moved}"


@pytest.mark.parametrize("name", JOINTS)
def test_articulated_part_starts_closed_and_the_expert_opens_it(rollouts, name):
    joint, start, reached = JOINTS[name]
    for seed in SEEDS:
        values = np.array([s[joint] for s in rollouts[(name, seed)]["states"]])
        assert abs(values[0] - start) < 0.01, f"{name}: {joint} starts at {values[0]}"
        assert values.max() >= reached and values[-1] >= reached, f"{name}: {joint} only got to {values.max()}"


def test_untouched_drawer_and_lid_stay_shut(scene):
    """Joint friction holds the parts still: after settling with the arm away, nothing drifts open."""
    for name, (joint, start, _) in JOINTS.items():
        task = make_task(name)
        scene.reset(task, 5, render=False)
        for _ in range(30):
            obs = scene.step(np.array([0.0, 0.0, 0.0, 1.0]), render=False)
        assert abs(obs.task_state[joint] - start) < 0.01, f"{name}: {joint} drifted to {obs.task_state[joint]}"


@pytest.mark.parametrize("name", LONG_TASKS)
def test_expert_stops_give_at_least_one_keyframe_per_stage(rollouts, name):
    run = rollouts[(name, SEEDS[0])]
    keyframes = discover_keyframes(run["joint_vel"], run["gripper"], velocity_columns=7)
    assert len(keyframes) >= LONG_TASKS[name], f"{name}: only {len(keyframes)} keyframes {keyframes}"
    # every gripper change is a keyframe
    changes = np.flatnonzero(np.diff(run["gripper"]) != 0) + 1
    assert set(changes.tolist()) <= set(keyframes)


def test_generated_furniture_has_the_documented_joints_and_frames():
    import pybullet
    from pybullet_utils.bullet_client import BulletClient

    from robohorizon_nodes.sim import articulated as art
    from robohorizon_nodes.sim import frames

    pb = BulletClient(connection_mode=pybullet.DIRECT)
    try:
        expected = {
            art.drawer_cabinet_urdf(): {"middle_drawer": pb.JOINT_PRISMATIC},
            art.sliding_cabinet_urdf(): {"left_door": pb.JOINT_PRISMATIC},
            art.shoe_box_urdf(): {"lid": pb.JOINT_REVOLUTE, "lid_handle": pb.JOINT_REVOLUTE},
            art.bookshelf_urdf(): {},
            art.container_urdf(0.2, 0.2, 0.05): {},
        }
        for urdf, joints in expected.items():
            body = art.load_urdf_text(pb, urdf, (0.1, -0.2, 0.625), yaw_rad=2.5)
            found = {pb.getJointInfo(body, j)[1].decode(): pb.getJointInfo(body, j)[2]
                     for j in range(pb.getNumJoints(body))}
            assert found == joints
            # The base-link frame, not PyBullet's centre-of-mass frame, is what to_world/to_local use.
            assert np.allclose(frames.to_world(pb, body, (0.0, 0.0, 0.0)), (0.1, -0.2, 0.625), atol=1e-6)
            point = (0.03, -0.07, 0.11)
            assert np.allclose(frames.to_local(pb, body, frames.to_world(pb, body, point)), point, atol=1e-6)
    finally:
        pb.disconnect()


def test_held_lid_handle_stays_level_while_the_lid_opens(scene):
    """The drop handle turns on its pin by about minus the lid angle: its tilt barely changes while held, so the
    fingers never have to twist it (a handle fixed to the lid wedged the fingers open or slipped)."""
    from robohorizon_nodes.sim import frames

    task = make_task("take_shoes_out_of_box")
    scene.reset(task, 8, render=False)
    handle_joint = frames.joint_index(scene.pb, task.bodies["box"], "lid_handle")
    tilts = []
    for action in task.expert(scene):
        obs = scene.step(action, render=False)
        lid_q = obs.task_state["lid.q"]
        if 0.3 < lid_q < 1.7 and not obs.gripper_open:
            tilts.append(lid_q + frames.joint_position(scene.pb, task.bodies["box"], handle_joint))
        if obs.task_state["open.box"] > 0.5 and obs.gripper_open:
            break
    # The lid turns through ~1.4 rad over these steps; a handle fixed to it would tilt just as much.
    assert len(tilts) > 10 and np.ptp(tilts) < 0.15, f"handle tilt ranged over {np.ptp(tilts):.3f} rad"
