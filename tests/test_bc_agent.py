"""The BC-alone baseline's Learner/Policy: learns the expert actions of a fixed demo batch, refuses non-finite
batches without changing anything, resumes bit-identically, and only ever emits actions the driver accepts."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from robohorizon_nodes.act.bc_agent import BCConfig, BCLearner, BCPolicy

torch.set_num_threads(1)
FEAT = (4, 8)


def demo_batch(seed=0, b=4, t=12):
    """Actions in policy units that are a fixed function of the features (so they can be learned)."""
    rng = np.random.default_rng(seed)
    feat = rng.normal(size=(b, t, *FEAT)).astype(np.float32)
    action = np.zeros((b, t, 4), np.float32)
    # CONTRACT.md: action[:, t] led to step t, so the expert's reply to feat[:, t] is action[:, t + 1].
    action[:, 1:, :3] = np.tanh(feat[:, :-1, 0, :3])
    action[:, 1:, 3] = np.sign(feat[:, :-1, 1, 0])
    is_first = np.zeros((b, t), bool)
    is_first[:, 0] = True
    return {"feat": feat, "action": action, "is_first": is_first, "is_demo": np.ones((b, t), bool),
            "reward": np.zeros((b, t), np.float32)}


def test_bc_moves_the_mean_toward_the_expert_actions():
    """Measured on a held-out batch: memorising a misaligned target (feat[t] -> action[t]) cannot pass."""
    learner = BCLearner(BCConfig(hidden=(64, 64), learning_rate=1e-3), FEAT, seed=0)
    batch, held = demo_batch(0, b=32), demo_batch(1, b=32)
    before = learner.loss(held)[1]["bc_mse"]
    for _ in range(150):
        learner.update(batch)
    after = learner.loss(held)[1]["bc_mse"]
    assert after < 0.3 * before, (before, after)


def test_is_first_transitions_are_not_bc_targets():
    learner = BCLearner(BCConfig(hidden=(16,)), FEAT, seed=0)
    batch = demo_batch()
    batch["is_first"][:, 5] = True                    # an episode boundary inside every sequence
    metrics = learner.loss(batch)[1]
    assert metrics["bc_steps"] == 4 * (12 - 1 - 1)


def test_non_finite_batch_raises_and_changes_nothing():
    learner = BCLearner(BCConfig(hidden=(16,)), FEAT, seed=0)
    weights = learner.export_policy()["sha256"]
    for key in ("feat", "action"):
        batch = demo_batch()
        batch[key][0, 3, 0] = np.nan if key == "feat" else np.inf
        with pytest.raises(ValueError, match=key):
            learner.update(batch)
    assert learner.export_policy()["sha256"] == weights and learner.updates == 0


def test_resume_gives_identical_next_losses(tmp_path):
    a = BCLearner(BCConfig(hidden=(16,)), FEAT, seed=3)
    for i in range(3):
        a.update(demo_batch(i))
    a.save(tmp_path / "bc.pt")
    b = BCLearner.load(tmp_path / "bc.pt")
    for i in range(3, 6):
        assert a.update(demo_batch(i))["bc_loss"] == b.update(demo_batch(i))["bc_loss"]


def test_policy_loads_exported_weights_and_emits_valid_sim_actions():
    learner = BCLearner(BCConfig(hidden=(16,)), FEAT, seed=0)
    learner.update(demo_batch())
    policy = BCPolicy(BCConfig(hidden=(16,)), FEAT, max_delta_m=0.02)
    bundle = learner.export_policy()
    policy.load_weights(bundle)
    feat = np.random.default_rng(1).normal(size=FEAT).astype(np.float32) * 100
    for explore in (False, True):
        a = policy.act(feat, explore)
        assert a.shape == (4,) and np.all(np.abs(a[:3]) <= 0.02) and a[3] in (0.0, 1.0)
    np.testing.assert_array_equal(policy.act(feat, False), policy.act(feat, False))   # eval mode: the mean
    with pytest.raises(ValueError, match="sha256"):
        policy.load_weights(bundle | {"weights": bundle["weights"][:-1] + b"x"})
