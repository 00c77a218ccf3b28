"""The BC-alone baseline's Learner/Policy: learns the expert actions of a fixed demo batch, refuses non-finite
batches without changing anything, resumes bit-identically, only ever emits actions the driver accepts, feeds
the previous action as the replay stores it, carries its feature standardisation in the exported weights, and
follows its one-cycle learning-rate schedule."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from robohorizon_nodes.act.bc_agent import BCConfig, BCLearner, BCPolicy, one_cycle_lr
from robohorizon_nodes.data.action_space import to_policy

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
    policy.reset()
    first = policy.act(feat, False)
    policy.reset()
    np.testing.assert_array_equal(first, policy.act(feat, False))   # eval mode: the mean
    with pytest.raises(ValueError, match="sha256"):
        policy.load_weights(bundle | {"weights": bundle["weights"][:-1] + b"x"})


def repeat_batch(seed=0, b=16, t=12):
    """Features that say nothing; the expert repeats its previous action (74% of the scripted expert's steps do)."""
    rng = np.random.default_rng(seed)
    first = np.concatenate([rng.uniform(-0.9, 0.9, (b, 3)), rng.choice([-1.0, 1.0], (b, 1))], axis=1)
    action = np.repeat(first[:, None], t, axis=1).astype(np.float32)
    action[:, 0] = 0.0                                # the replay's zeros at is_first
    is_first = np.zeros((b, t), bool)
    is_first[:, 0] = True
    return {"feat": rng.normal(size=(b, t, *FEAT)).astype(np.float32), "action": action, "is_first": is_first,
            "is_demo": np.ones((b, t), bool), "reward": np.zeros((b, t), np.float32)}


def test_previous_action_input_lets_bc_learn_what_the_features_cannot_tell():
    """feat[t] carries nothing, action[t + 1] = action[t]: only the previous action (action[:, t], aligned with
    feat[:, t]) predicts the target. Without the input (or with it misaligned) held-out MSE stays near chance."""
    errors = {}
    for prev in (True, False):
        learner = BCLearner(BCConfig(hidden=(64,), prev_action=prev, prev_action_gripper=True, schedule_updates=300),
                            FEAT, seed=0)
        for i in range(300):
            learner.update(repeat_batch(i % 8))
        errors[prev] = learner.loss(repeat_batch(99))[1]["bc_mse"]
    # 1 of the 11 targets follows the zeros of an episode start and stays unpredictable either way
    assert errors[True] < 0.3 * errors[False], errors


def test_policy_feeds_its_own_last_action_as_the_replay_stores_it():
    learner = BCLearner(BCConfig(hidden=(16,)), FEAT, seed=0)
    learner.update(demo_batch())
    policy = BCPolicy(BCConfig(hidden=(16,)), FEAT, max_delta_m=0.02)
    policy.load_weights(learner.export_policy())
    feat = np.random.default_rng(2).normal(size=FEAT).astype(np.float32)
    assert torch.count_nonzero(policy.prev_action) == 0
    a = policy.act(feat, explore=True)
    np.testing.assert_array_equal(policy.prev_action[0, 0].numpy(), to_policy(a, 0.02))   # gripper exactly +-1
    policy.reset()
    assert torch.count_nonzero(policy.prev_action) == 0


def test_standardisation_moments_travel_with_the_exported_weights():
    learner = BCLearner(BCConfig(hidden=(16,)), FEAT, seed=0)
    for i in range(5):
        batch = demo_batch(i)
        batch["feat"] = batch["feat"] * 10.0 + 50.0
        learner.update(batch)
    norm = learner.actor.norm
    assert abs(float(norm.mean.mean()) - 50.0) < 1.5
    assert abs(float(torch.sqrt(norm.m2 / (norm.count - 1)).mean()) - 10.0) < 1.0
    policy = BCPolicy(BCConfig(hidden=(16,)), FEAT, max_delta_m=0.02)
    policy.load_weights(learner.export_policy())
    feat = (np.random.default_rng(3).normal(size=FEAT) * 10 + 50).astype(np.float32)
    with torch.no_grad():
        mean, _ = learner.actor.eval()(torch.from_numpy(feat)[None], torch.zeros(1, 4))
    expected = mean[0].numpy().copy()
    expected[3] = float(expected[3] > 0) * 2 - 1
    np.testing.assert_allclose(to_policy(policy.act(feat, False), 0.02)[:3], np.clip(expected[:3], -1, 1), atol=1e-5)


def test_one_cycle_schedule_rises_then_falls_and_the_optimiser_follows_it():
    cfg = BCConfig(hidden=(16,), learning_rate=1e-3, schedule_updates=100, warmup_fraction=0.3)
    lrs = [one_cycle_lr(cfg, i) for i in range(100)]
    assert lrs[0] == pytest.approx(1e-3 / 25) and max(lrs) == pytest.approx(1e-3)
    assert int(np.argmax(lrs)) == 30 and lrs[-1] < 1e-5
    assert one_cycle_lr(BCConfig(learning_rate=2e-4), 12345) == 2e-4          # no schedule: constant
    learner = BCLearner(cfg, FEAT, seed=0)
    seen = [learner.update(demo_batch(i % 3))["bc_lr"] for i in range(40)]
    assert seen == pytest.approx(lrs[:40])
    assert learner.opt.param_groups[0]["lr"] == pytest.approx(lrs[39])


def test_a_stored_config_without_the_new_inputs_rebuilds_its_own_network():
    old = BCConfig.from_dict({"hidden": [16], "learning_rate": 3e-4, "min_std": 0.1, "max_std": 1.0,
                              "grad_clip": 100.0, "explore_scale": 1.0})
    assert old.prev_action is False and old.standardize is False and old.hidden == (16,)
    assert BCConfig.from_dict({"hidden": [16], "prev_action": True}).prev_action_gripper is True


def test_prev_action_dropout_zeroes_that_share_of_training_inputs_and_none_at_evaluation():
    learner = BCLearner(BCConfig(hidden=(16,), prev_action_dropout=0.4), FEAT, seed=0)
    seen = []
    forward = learner.actor.forward
    learner.actor.forward = lambda feat, prev=None: (seen.append(prev.detach().clone()), forward(feat, prev))[1]
    batch = repeat_batch(0, b=64)
    learner.update(batch)
    zeroed = (seen[-1].abs().sum(-1) == 0)[:, 1:]     # step 0's previous action is the episode start's zeros
    assert 0.3 < float(zeroed.float().mean()) < 0.5
    learner.loss(batch)                                # evaluation: every previous action as it was
    assert not bool((seen[-1].abs().sum(-1) == 0)[:, 1:].any())
    with pytest.raises(ValueError, match="prev_action_dropout"):
        BCConfig(prev_action_dropout=1.0).validate()


def test_without_the_previous_gripper_the_actor_cannot_see_it_in_training_or_acting():
    learner = BCLearner(BCConfig(hidden=(16,), prev_action_gripper=False), FEAT, seed=0)
    feat = torch.from_numpy(np.random.default_rng(4).normal(size=(1, *FEAT)).astype(np.float32))
    closed, opened = torch.tensor([[0.3, -0.2, 0.1, -1.0]]), torch.tensor([[0.3, -0.2, 0.1, 1.0]])
    with torch.no_grad():
        assert torch.equal(learner.actor(feat, closed)[0], learner.actor(feat, opened)[0])
        moved = torch.tensor([[-0.3, -0.2, 0.1, -1.0]])
        assert not torch.equal(learner.actor(feat, closed)[0], learner.actor(feat, moved)[0])


def test_previous_actions_history_is_most_recent_first_and_zero_across_episode_starts():
    from robohorizon_nodes.act.bc_agent import previous_actions  # noqa: PLC0415

    t_len = 7
    action = np.arange(1, t_len + 1, dtype=np.float32)[None, :, None].repeat(4, -1)   # action[:, t] = t + 1
    is_first = np.zeros((1, t_len), bool)
    is_first[0, 4] = True                                 # a new episode starts at step 4 (its action[4] is "none")
    prev, known = previous_actions(action, is_first, k=3)
    assert prev.shape == (1, t_len - 1, 3, 4)
    x = prev[0, :, :, 0]
    np.testing.assert_array_equal(x[3], [4, 3, 2])        # step 3: the actions before steps 3, 2, 1
    np.testing.assert_array_equal(x[4], [0, 0, 0])        # step 4 starts an episode: nothing before it
    np.testing.assert_array_equal(x[5], [6, 0, 0])        # step 5: one action of its episode, then nothing
    np.testing.assert_array_equal(known[0], [False, False, True, True, True, True])   # steps 0, 1 reach before
    one, known1 = previous_actions(action, is_first, k=1)  # k = 1 is the last action, zero at an episode start
    np.testing.assert_array_equal(one[0, :, 0, 0], [1, 2, 3, 4, 0, 6])
    assert known1.all()
    is_first[0, 0] = True                                 # the sequence starts an episode: history known (zeros)
    _, known = previous_actions(action, is_first, k=3)
    assert known.all()


def test_policy_with_a_history_of_actions_shifts_it_each_step_and_trains_on_known_windows():
    cfg = BCConfig(hidden=(16,), prev_actions=3)
    learner = BCLearner(cfg, FEAT, seed=0)
    metrics = learner.update(demo_batch())
    assert np.isfinite(metrics["bc_loss"])
    policy = BCPolicy(cfg, FEAT, max_delta_m=0.02)
    policy.load_weights(learner.export_policy())
    rng = np.random.default_rng(2)
    seen = [policy.act(rng.normal(size=FEAT).astype(np.float32), explore=True) for _ in range(2)]
    hist = policy.prev_action[0].numpy()
    np.testing.assert_array_equal(hist[0], to_policy(seen[1], 0.02))
    np.testing.assert_array_equal(hist[1], to_policy(seen[0], 0.02))
    np.testing.assert_array_equal(hist[2], 0.0)
    with pytest.raises(ValueError, match="prev_actions"):
        BCConfig(prev_actions=0).validate()
