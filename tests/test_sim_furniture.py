"""The FurnitureBench assembly analogues (lamp, round table, cabinet): the expert assembles them with the stages
in the paper's order, the screw predicates read the physics (the part really turns, a misaligned part never
engages), and a seed gives one layout, deterministically."""

from __future__ import annotations

import numpy as np
import pytest

from robohorizon_nodes.sense.keyframes import discover_keyframes
from robohorizon_nodes.sim.scene import Scene
from robohorizon_nodes.sim.task_spec import completed_stages
from robohorizon_nodes.sim.tasks import TASKS, make_task
from tests.test_sim_long_tasks import _rollout

# task -> paper horizon (Appendix "FurnitureBench Tasks")
FURNITURE_TASKS = {name: h for name, h in {"lamp": 7, "round_table": 8, "cabinet": 11}.items() if name in TASKS}
# task -> (screw-angle state value, the part whose body turns with it)
SCREWS = {"lamp": [("bulb.screw_rad", "bulb")],
          "round_table": [("leg.screw_rad", "leg"), ("tabletop.screw_rad", "tabletop")],
          "cabinet": [("top.screw_rad", "top")]}
SEEDS = (3, 42)


@pytest.fixture(scope="module")
def scene():
    with Scene() as s:
        yield s


@pytest.fixture(scope="module")
def rollouts(scene):
    return {(name, seed): _rollout(scene, make_task(name), seed) for name in FURNITURE_TASKS for seed in SEEDS}


def test_registry_holds_the_furniture_tasks_with_paper_horizons():
    assert "lamp" in FURNITURE_TASKS
    for name, horizon in FURNITURE_TASKS.items():
        spec = TASKS[name].spec
        assert spec.name == name and spec.horizon == horizon == len(spec.stages)
        assert len(spec.descriptions) >= 3 and len(spec.conditions) >= 2 and spec.success_text


@pytest.mark.parametrize("name", FURNITURE_TASKS)
def test_expert_assembles_within_the_step_limit(rollouts, name):
    for seed in SEEDS:
        run = rollouts[(name, seed)]
        assert run["success"], f"{name} expert failed on seed {seed} after {run['steps']} steps"
        assert run["steps"] < TASKS[name].spec.max_steps


@pytest.mark.parametrize("name", FURNITURE_TASKS)
def test_stages_complete_one_after_another_in_order(rollouts, name):
    for seed in SEEDS:
        run = rollouts[(name, seed)]
        counts = [completed_stages(run["task"].spec, s) for s in run["states"]]
        changes = [b for a, b in zip(counts, counts[1:]) if b != a]
        assert counts[0] == 0
        assert changes == list(range(1, FURNITURE_TASKS[name] + 1)), f"{name} seed {seed}: stages went {changes}"


@pytest.mark.parametrize("name", FURNITURE_TASKS)
def test_a_screwed_part_really_turned_by_its_screw_angle(rollouts, name):
    """The screw angle is the spinner joint's; the part's own body yaw (unwrapped) must have turned by it,
    clockwise seen from above, and nothing counts as screwed before the part advanced the whole thread."""
    for seed in SEEDS:
        states = rollouts[(name, seed)]["states"]
        for angle_key, part in SCREWS[name]:
            yaw = np.unwrap([s[f"{part}.yaw_rad"] for s in states])
            angle = np.array([s[angle_key] for s in states])
            engaged = np.array([s[f"engaged.{part}"] for s in states]) > 0.5
            first = int(np.argmax(engaged))
            assert engaged.any() and angle[-1] > 5.5, f"{name} seed {seed}: {part} turned only {angle[-1]:.2f} rad"
            turned = -(yaw[-1] - yaw[first])
            assert abs(turned - (angle[-1] - angle[first])) < 0.25, (name, seed, part, turned, angle[-1])
            screwed = np.array([s[f"screwed.{part}"] for s in states]) > 0.5
            advance = np.array([s[f"{part}.advance_m"] for s in states])
            assert not screwed[:first + 1].any() and (advance[screwed] > 0.017).all()


@pytest.mark.parametrize("name", FURNITURE_TASKS)
def test_a_misaligned_insertion_never_engages_the_thread(scene, name):
    """The expert aims 12 mm off the socket's axis: the part lands on the collar, the thread never engages,
    nothing is screwed, and the task fails (the alignment is measured, not assumed)."""
    task = make_task(name)
    task.insert_offset_m = (0.012, 0.0)
    run = _rollout(scene, task, SEEDS[0])
    engaged_keys = [k for k in run["states"][0] if k.startswith("engaged.")]
    first_key = engaged_keys[0]
    assert not any(s[first_key] > 0.5 for s in run["states"]), f"{name}: {first_key} engaged although misaligned"
    assert not run["success"]


def test_lamp_hood_on_an_unscrewed_bulb_is_no_assembled_lamp(scene):
    """Skipping the press: the bulb is engaged but not screwed in, so the task is not a success whatever the
    hood does (its skirt reaches the base only if the bulb is in)."""
    task = make_task("lamp")
    task.skip_press = True
    run = _rollout(scene, task, SEEDS[1])
    final = run["states"][-1]
    assert final["engaged.bulb"] > 0.5 and final["screwed.bulb"] < 0.5 and not run["success"]


@pytest.mark.parametrize("name", FURNITURE_TASKS)
def test_same_seed_same_episode_and_seeds_move_the_parts(scene, rollouts, name):
    first = rollouts[(name, SEEDS[0])]
    again = _rollout(scene, make_task(name), SEEDS[0])
    assert first["steps"] == again["steps"]
    assert all(a == b for a, b in zip(first["states"], again["states"])), f"{name}: seed {SEEDS[0]} is not deterministic"
    start = [scene.reset(make_task(name), seed, render=False).task_state for seed in (0, 1)]
    moved = [k for k in start[0] if k.split(".")[-1] in ("x", "y") and abs(start[0][k] - start[1][k]) > 0.005]
    assert len(moved) >= 4, f"{name}: seeds 0 and 1 differ only in {moved}"


@pytest.mark.parametrize("name", FURNITURE_TASKS)
def test_expert_stops_give_at_least_one_keyframe_per_stage(rollouts, name):
    run = rollouts[(name, SEEDS[0])]
    keyframes = discover_keyframes(run["joint_vel"], run["gripper"], velocity_columns=7)
    assert len(keyframes) >= FURNITURE_TASKS[name], f"{name}: only {len(keyframes)} keyframes"
    changes = np.flatnonzero(np.diff(run["gripper"]) != 0) + 1
    assert set(changes.tolist()) <= set(keyframes)
