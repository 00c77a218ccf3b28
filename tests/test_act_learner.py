"""The Learner and Policy (act/): determinism, bit-identical resume, bad batches, skipped updates, export."""

import numpy as np
import pytest
import torch

from robohorizon_nodes.act.actor_input import actor_input, observed
from robohorizon_nodes.act.learner import Learner
from robohorizon_nodes.act.policy import Policy
from robohorizon_nodes.data.action_space import to_policy, to_sim
from tests.agent_batches import FEAT_SHAPE, make_batch, tiny_config

torch.set_num_threads(1)
LOSSES = ("wm_loss", "feat_loss", "reward_loss", "kl", "actor_loss", "critic_loss", "bc_loss")


def _losses(learner, batches):
    out = []
    for batch in batches:
        metrics = learner.update(batch)
        out.append([metrics[k] for k in LOSSES])
    return out


def _params(learner):
    mods = (learner.world_model, learner.behavior)
    return [p.detach().clone() for m in mods for p in m.state_dict().values()]


def test_same_seed_gives_identical_first_five_losses():
    batches = [make_batch(seed=i) for i in range(5)]
    a = _losses(Learner(tiny_config(), FEAT_SHAPE, seed=3), batches)
    b = _losses(Learner(tiny_config(), FEAT_SHAPE, seed=3), batches)
    c = _losses(Learner(tiny_config(), FEAT_SHAPE, seed=4), batches)
    assert a == b
    assert a != c


def test_resume_from_a_checkpoint_gives_identical_next_losses(tmp_path):
    cfg = tiny_config(slow_target_every=3)  # the target copy falls inside the resumed stretch
    batches = [make_batch(seed=i) for i in range(6)]
    learner = Learner(cfg, FEAT_SHAPE, seed=0)
    _losses(learner, batches[:2])
    learner.save(tmp_path / "ckpt.pt")
    expected = _losses(learner, batches[2:])
    assert not list(tmp_path.glob(".*tmp*"))  # the atomic write left no temp file
    resumed = Learner.load(tmp_path / "ckpt.pt")
    assert resumed.updates == 2
    assert _losses(resumed, batches[2:]) == expected
    other = Learner(cfg, FEAT_SHAPE, seed=9)  # restore() into an existing learner
    other.restore(tmp_path / "ckpt.pt")
    assert _losses(other, batches[2:]) == expected


@pytest.mark.parametrize("key,value", [("feat", np.nan), ("feat", np.inf), ("action", np.nan), ("action", -np.inf),
                                       ("reward", np.nan)])
def test_a_batch_with_nan_or_inf_raises_naming_the_key_and_changes_nothing(key, value):
    learner = Learner(tiny_config(), FEAT_SHAPE, seed=0)
    learner.update(make_batch(seed=0))
    before = _params(learner)
    rng_before = learner.generator.get_state()
    batch = make_batch(seed=1)
    batch[key].reshape(-1)[5] = value
    with pytest.raises(ValueError, match=key):
        learner.update(batch)
    assert all(torch.equal(x, y) for x, y in zip(before, _params(learner)))
    assert torch.equal(rng_before, learner.generator.get_state())
    assert learner.updates == 1


def test_a_batch_of_the_wrong_shape_raises_naming_the_key():
    batch = make_batch()
    batch["action"] = batch["action"][..., :3]
    with pytest.raises(ValueError, match="action"):
        Learner(tiny_config(), FEAT_SHAPE, seed=0).update(batch)


def test_a_non_finite_loss_skips_the_update_and_counts_it(monkeypatch):
    learner = Learner(tiny_config(), FEAT_SHAPE, seed=0)
    before = _params(learner)
    real_loss = learner.world_model.loss

    def nan_loss(*args, **kwargs):
        loss, metrics, post = real_loss(*args, **kwargs)
        return loss * float("nan"), metrics, post

    monkeypatch.setattr(learner.world_model, "loss", nan_loss)
    metrics = learner.update(make_batch())
    assert metrics["skipped_updates"] == 1 and metrics["updates"] == 0
    assert all(torch.equal(x, y) for x, y in zip(before, _params(learner)))
    monkeypatch.undo()
    assert learner.update(make_batch())["updates"] == 1


def _actor_after_one_update(bc_scale, batch):
    learner = Learner(tiny_config(bc_scale=bc_scale), FEAT_SHAPE, seed=0)
    metrics = learner.update(batch)
    return metrics, [p.detach().clone() for p in learner.behavior.actor.parameters()]


def test_bc_scale_weights_the_bc_loss_in_the_actors_update():
    """bc_scale 0 leaves the actor exactly where the same update of a batch without demos leaves it; 1 and 3 move
    it elsewhere, and differently from each other: the scale reaches the actor's gradient."""
    with_demos, without_demos = make_batch(seed=0, demo=True), make_batch(seed=0, demo=False)
    metrics, zero = _actor_after_one_update(0.0, with_demos)
    assert metrics["bc_transitions"] > 0 and metrics["bc_loss"] != 0.0 and metrics["updates"] == 1
    _, no_demos = _actor_after_one_update(1.0, without_demos)
    _, one = _actor_after_one_update(1.0, with_demos)
    _, three = _actor_after_one_update(3.0, with_demos)
    assert all(torch.equal(a, b) for a, b in zip(zero, no_demos))
    assert not all(torch.equal(a, b) for a, b in zip(zero, one))
    assert not all(torch.equal(a, b) for a, b in zip(one, three))


def test_imagined_horizon_metric_is_the_capped_steps_left():
    learner = Learner(tiny_config(horizon_cap=2), FEAT_SHAPE, seed=0)
    batch = make_batch(horizon_len=3)  # steps left cycle 3, 2, 1 -> capped 2, 2, 1
    expected = np.minimum(batch["steps_to_horizon_end"], 2).mean()
    assert learner.update(batch)["imag_horizon_mean"] == pytest.approx(expected)


def test_exported_policy_loads_checks_its_sha256_and_acts_in_range():
    learner = Learner(tiny_config(), FEAT_SHAPE, seed=0)
    learner.update(make_batch())
    bundle = learner.export_policy()
    assert bundle["version"] == 1 and learner.export_policy(version=7)["version"] == 7
    policy = Policy(tiny_config(), FEAT_SHAPE, max_delta_m=0.02)
    policy.load_weights(bundle)
    feats = make_batch(batch=1, steps=5)["feat"][0]
    eval_run = [policy.act(f, explore=False) for f in feats]
    policy.reset()
    assert all(np.array_equal(a, b) for a, b in zip(eval_run, [policy.act(f, explore=False) for f in feats]))
    policy.reset()
    explore_run = [policy.act(f, explore=True) for f in feats]
    assert any(not np.array_equal(a, b) for a, b in zip(eval_run, explore_run))
    for a in eval_run + explore_run:
        assert a.shape == (4,) and np.all(np.abs(a[:3]) <= 0.02) and a[3] in (0.0, 1.0)
    bad = dict(bundle, weights=bundle["weights"][:-1] + bytes([bundle["weights"][-1] ^ 1]))
    with pytest.raises(ValueError, match="sha256"):
        policy.load_weights(bad)


@pytest.mark.parametrize("feat_standardize,actor_obs,actor_state", [
    (False, False, True), (True, False, True), (False, True, True), (True, True, True), (True, True, False),
    (True, False, False)])
def test_policy_eval_matches_the_learners_actor_mode_on_the_same_states(feat_standardize, actor_obs, actor_state):
    """The policy's recurrent step is the learner's posterior step (same weights, latent mode, action mode), fed
    the previous action as the replay serves it to the learner (sim units and back: the gripper at exactly +-1);
    with agent.feat_standardize the encoder's running moments travel in the bundle, with agent.actor_obs the actor
    reads the standardised tokens and the previous xyz beside the state (in their place with actor_state false)."""
    cfg = tiny_config(feat_standardize=feat_standardize, actor_obs=actor_obs, actor_state=actor_state)
    learner = Learner(cfg, FEAT_SHAPE, seed=0)
    learner.update(make_batch())
    policy = Policy(cfg, FEAT_SHAPE, max_delta_m=1.0)
    policy.load_weights(learner.export_policy())
    feats = make_batch(batch=1, steps=4)["feat"][0]
    wm, actor = learner.world_model, learner.behavior.actor
    state, prev = wm.rssm.initial(1), torch.zeros(1, 4)
    with torch.no_grad():
        for f in feats:
            f_t = torch.as_tensor(f)[None]
            state, _ = wm.rssm.obs_step(state, prev, wm.encoder(f_t), sample=False)
            obs = observed(wm.encoder, f_t, prev) if cfg.actor_reads_obs else None
            mode = actor(actor_input(wm.rssm.features(state), obs, actor_state)).mode()
            got = policy.act(f, explore=False)
            np.testing.assert_allclose(got[:3], mode[0, :3].numpy(), rtol=1e-5, atol=1e-6)
            assert got[3] == float(mode[0, 3] > 0)
            prev = torch.from_numpy(to_policy(to_sim(mode[0].numpy(), 1.0), 1.0))[None]
            assert abs(float(prev[0, 3])) == 1.0


def test_bf16_autocast_updates_with_finite_losses():
    learner = Learner(tiny_config(precision="bf16"), FEAT_SHAPE, seed=0)
    metrics = [learner.update(make_batch(seed=i)) for i in range(3)]
    assert learner.updates == 3 and learner.skipped_updates == 0
    assert all(np.isfinite(m[k]) for m in metrics for k in LOSSES)


def test_imag_start_stride_keeps_each_starts_own_horizon():
    learner = Learner(tiny_config(imag_start_stride=2, horizon_cap=5), FEAT_SHAPE, seed=0)
    batch = make_batch(steps=8, horizon_len=3)  # steps left 3 2 1 3 2 1 3 2; every 2nd: 3 1 2 3
    assert learner.update(batch)["imag_horizon_mean"] == pytest.approx(np.mean([3, 1, 2, 3]))


@pytest.mark.parametrize("preset", ["paper", "cpu", "tiny"])
def test_agent_presets_load_and_validate(preset):
    from robohorizon_nodes.config import ConfigError, load_section

    cfg = load_section("agent", preset=preset)
    assert cfg.horizon_cap >= 1 and cfg.kl_balance == 0.8
    with pytest.raises(ConfigError, match="encoder"):
        load_section("agent", preset=preset, overrides={"encoder": "conv"})


def test_slow_critic_target_is_copied_every_n_updates():
    learner = Learner(tiny_config(slow_target_every=2), FEAT_SHAPE, seed=0)
    same = lambda: all(torch.equal(a, b) for a, b in zip(learner.behavior.critic.state_dict().values(),  # noqa: E731
                                                         learner.behavior.target_critic.state_dict().values()))
    learner.update(make_batch(seed=0))
    assert not same()
    learner.update(make_batch(seed=1))
    assert same()


def test_actor_cycle_updates_anneals_the_actors_learning_rate_then_returns_to_actor_lr(tmp_path):
    """The first actor_cycle_updates follow the one-cycle shape (act/lr_schedule.py) peaking at actor_cycle_lr; the
    optimiser steps at that rate, a resumed learner goes on from its update count, and past the cycle actor_lr
    holds again; the world model's and critic's rates never move."""
    from robohorizon_nodes.act.lr_schedule import one_cycle  # noqa: PLC0415 (only this test reads the shape)

    cfg = tiny_config(actor_cycle_updates=10, actor_cycle_lr=2e-3, actor_lr=1e-4)
    learner = Learner(cfg, FEAT_SHAPE, seed=0)
    seen = []
    for i in range(4):
        seen.append(learner.update(make_batch(seed=i))["actor_lr"])
        assert learner.actor_opt.param_groups[0]["lr"] == pytest.approx(seen[-1])
    learner.save(tmp_path / "ckpt.pt")
    resumed = Learner.load(tmp_path / "ckpt.pt")
    seen += [resumed.update(make_batch(seed=i))["actor_lr"] for i in range(4, 12)]
    expected = [one_cycle(2e-3, 10, update=u) for u in range(10)] + [1e-4, 1e-4]
    assert seen == pytest.approx(expected)
    assert max(seen) == pytest.approx(2e-3) and seen[9] < 2e-3 / 20
    assert resumed.wm_opt.param_groups[0]["lr"] == cfg.wm_lr
    assert resumed.critic_opt.param_groups[0]["lr"] == cfg.critic_lr
    constant = Learner(tiny_config(actor_lr=3e-4), FEAT_SHAPE, seed=0)
    assert [constant.update(make_batch(seed=i))["actor_lr"] for i in range(3)] == [3e-4] * 3


def _demo_and_online(seed=0):
    """A 4-row batch whose first row is a demo and the other three online rows of different sequences."""
    batch = make_batch(seed=seed)
    batch["is_demo"][:] = False
    batch["is_demo"][0] = True
    return batch


def _captured_starts(learner, batch):
    """The world model's posterior (T, B, ...) and the starts the actor-critic losses got from one update."""
    seen = {}
    wm_loss, losses = learner.world_model.loss, learner.behavior.losses

    def wm(*args, **kwargs):
        out = wm_loss(*args, **kwargs)
        seen["post"] = {k: v.detach().clone() for k, v in out[2].items()}
        return out

    def behavior(world_model, start, starts_left, *args, **kwargs):
        seen["start"], seen["left"] = {k: v.clone() for k, v in start.items()}, starts_left.clone()
        return losses(world_model, start, starts_left, *args, **kwargs)

    learner.world_model.loss, learner.behavior.losses = wm, behavior
    metrics = learner.update(batch)
    return seen, metrics


def test_imag_starts_demo_imagines_from_the_demo_rows_posterior_states_only():
    batch = _demo_and_online()
    seen, metrics = _captured_starts(Learner(tiny_config(imag_starts="demo", imag_start_stride=2), FEAT_SHAPE,
                                             seed=0), batch)
    t_len = batch["feat"].shape[1]
    assert metrics["imag_starts"] == t_len // 2     # one demo row, every 2nd step
    for key, post in seen["post"].items():
        assert torch.equal(seen["start"][key], post[::2, 0])
    assert torch.equal(seen["left"], torch.as_tensor(batch["steps_to_horizon_end"][0, ::2], dtype=seen["left"].dtype))
    everything, metrics_all = _captured_starts(Learner(tiny_config(imag_start_stride=2), FEAT_SHAPE, seed=0), batch)
    assert metrics_all["imag_starts"] == 4 * t_len // 2
    for key, post in everything["post"].items():
        assert torch.equal(everything["start"][key], post[::2].flatten(0, 1))


def test_imag_starts_demo_on_a_batch_without_demo_rows_starts_from_every_row():
    batch = make_batch(seed=0, demo=False)
    _, metrics = _captured_starts(Learner(tiny_config(imag_starts="demo"), FEAT_SHAPE, seed=0), batch)
    assert metrics["imag_starts"] == batch["feat"].shape[0] * batch["feat"].shape[1]
    assert np.isfinite(metrics["actor_loss"])


def test_imag_starts_must_be_a_known_mode():
    from robohorizon_nodes.config import ConfigError, load_section  # noqa: PLC0415

    with pytest.raises((ConfigError, ValueError), match="imag_starts"):
        load_section("agent", preset="tiny", overrides={"imag_starts": "expert"})
