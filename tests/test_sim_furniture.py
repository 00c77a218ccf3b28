"""The FurnitureBench assembly analogues' screws (lamp, round table, cabinet): the screw predicates read the
physics (the part really turns, a misaligned part never engages, an unpressed part is not screwed), and a seed
gives one episode, deterministically. Expert success, stage order, layouts per seed and keyframes are tested
with the other long-horizon tasks in tests/test_sim_long_tasks.py."""

from __future__ import annotations

import numpy as np
import pytest

from robohorizon_nodes.sim.scene import Scene
from robohorizon_nodes.sim.tasks import make_task
from tests.test_sim_long_tasks import _rollout

FURNITURE_TASKS = ("lamp", "round_table", "cabinet")
# task -> (screw-angle state value, the part whose body turns with it)
SCREWS = {"lamp": [("bulb.screw_rad", "bulb")],
          "round_table": [("leg.screw_rad", "leg"), ("tabletop.screw_rad", "tabletop")],
          "cabinet": [("top.screw_rad", "top")]}
SEEDS = (7,)   # tests/test_sim_long_tasks.py rolls out seeds 3 and 42


@pytest.fixture(scope="module")
def scene():
    with Scene() as s:
        yield s


@pytest.fixture(scope="module")
def rollouts(scene):
    return {(name, seed): _rollout(scene, make_task(name), seed) for name in FURNITURE_TASKS for seed in SEEDS}


@pytest.mark.parametrize("name", FURNITURE_TASKS)
def test_a_screwed_part_really_turned_by_its_screw_angle(rollouts, name):
    """The screw angle is the spinner joint's; the part's own body yaw (unwrapped) must have turned by it,
    clockwise seen from above, and nothing counts as screwed before the part advanced the whole thread."""
    for seed in SEEDS:
        assert rollouts[(name, seed)]["success"], f"{name} expert failed on seed {seed}"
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
    run = _rollout(scene, task, SEEDS[0])
    final = run["states"][-1]
    assert final["engaged.bulb"] > 0.5 and final["screwed.bulb"] < 0.5 and not run["success"]


@pytest.mark.parametrize("name", FURNITURE_TASKS)
def test_same_seed_same_episode(scene, rollouts, name):
    first = rollouts[(name, SEEDS[0])]
    again = _rollout(scene, make_task(name), SEEDS[0])
    assert first["steps"] == again["steps"]
    same = all(a == b for a, b in zip(first["states"], again["states"]))
    assert same, f"{name}: seed {SEEDS[0]} is not deterministic"


