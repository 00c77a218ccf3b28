"""Noise on the expert's executed action (DART demos): the recorded action is the expert's own, the arm leaves the
clean path and the expert brings it back, and its still steps and gripper are never perturbed."""

from __future__ import annotations

import numpy as np
import pytest

from robohorizon_nodes.sim.action_noise import ActionNoise
from robohorizon_nodes.sim.env import rollout_expert
from robohorizon_nodes.sim.scene import Scene

TASK = "put_rubbish_in_bin"


def test_perturb_leaves_still_steps_and_the_gripper_alone_and_is_seeded():
    still = np.array([0.0, 0.0, 0.0, 0.0], np.float32)
    move = np.array([0.02, -0.01, 0.0, 1.0], np.float32)
    a, b = ActionNoise(0.01, prob=1.0, seed=3), ActionNoise(0.01, prob=1.0, seed=3)
    for _ in range(20):
        assert np.array_equal(a.perturb(still), still)
        pa, pb = a.perturb(move), b.perturb(move)
        assert np.array_equal(pa, pb) and pa[3] == 1.0 and not np.array_equal(pa[:3], move[:3])
    never = ActionNoise(0.05, prob=0.0, seed=0)
    assert all(np.array_equal(never.perturb(move), move) for _ in range(20))
    half = ActionNoise(0.01, prob=0.5, seed=1)
    changed = np.mean([not np.array_equal(half.perturb(move), move) for _ in range(2000)])
    assert 0.45 < changed < 0.55  # binomial(2000, 0.5): sd 1.1 points


@pytest.mark.parametrize("kwargs", [{"sigma_m": -0.01}, {"sigma_m": float("nan")}, {"sigma_m": 0.01, "prob": 1.2}])
def test_bad_noise_settings_are_refused(kwargs):
    with pytest.raises(ValueError):
        ActionNoise(**kwargs)


def _gripper_path(episode) -> np.ndarray:
    return np.stack([episode.state_column(f"gripper.{k}") for k in "xyz"], axis=1)


def test_a_noisy_demo_records_the_experts_actions_executes_perturbed_ones_and_still_succeeds():
    with Scene() as scene:
        clean = rollout_expert(scene, TASK, seed=0)
        executed: list[np.ndarray] = []
        step = scene.step

        def spy(action, *args, **kwargs):
            executed.append(np.asarray(action, np.float32).copy())
            return step(action, *args, **kwargs)

        scene.step = spy
        try:
            noisy = rollout_expert(scene, TASK, seed=0, noise=ActionNoise(0.02, prob=0.5, seed=0))
        finally:
            del scene.step
        replay = rollout_expert(scene, TASK, seed=0, noise=ActionNoise(0.02, prob=0.5, seed=0))
    assert clean.succeeded and noisy.succeeded
    assert noisy.meta["action_noise"] == {"sigma_m": 0.02, "prob": 0.5} and "action_noise" not in clean.meta
    recorded = noisy.action[:-1]
    executed = np.stack(executed)
    assert recorded.shape == executed.shape
    perturbed = np.any(recorded != executed, axis=1)
    # Noise only where the expert moves, on about half of those steps, never on the gripper.
    moving = np.any(recorded[:, :3] != 0, axis=1)
    assert not np.any(perturbed & ~moving)
    assert 0.3 < perturbed[moving].mean() < 0.7
    assert np.array_equal(recorded[:, 3], executed[:, 3])
    # What is recorded is the expert's own command: inside the action box, where the executed one often is not.
    assert np.all(np.abs(recorded[:, :3]) <= scene.cfg.max_delta_m + 1e-7)
    # The arm leaves the clean path (by more than a centimetre somewhere) and the demo is reproducible.
    path, clean_path = _gripper_path(noisy), _gripper_path(clean)
    off = np.min(np.linalg.norm(path[:, None] - clean_path[None], axis=-1), axis=1)
    assert off.max() > 0.01
    assert np.array_equal(replay.action, noisy.action) and np.array_equal(replay.state, noisy.state)
