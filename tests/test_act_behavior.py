"""The behaviour (act/): lambda-returns, per-start key-horizon imagination, BC, the actor's distribution and the
action space."""

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from robohorizon_nodes.act.actor_input import PREV_ACTION_DIMS, actor_input_dim
from robohorizon_nodes.act.behavior import Actor, Behavior, bc_loss, horizon_mask, imagination_horizon, lambda_returns
from robohorizon_nodes.act.truncated_normal import TruncatedNormal
from robohorizon_nodes.data.action_space import to_policy, to_sim
from robohorizon_nodes.plan.world_model import WorldModel
from tests.agent_batches import FEAT_SHAPE, tiny_config

torch.set_num_threads(1)


def test_lambda_return_equals_a_hand_computation():
    g, lam = 0.9, 0.5
    r = torch.tensor([[1.0, 1.0, 1.0], [2.0, 2.0, 2.0], [3.0, 3.0, 3.0]])  # (H=3, B=3): r_1, r_2, r_3
    v = torch.tensor([[10.0, 10.0, 10.0], [20.0, 20.0, 20.0], [30.0, 30.0, 30.0]])  # v(s_1) .. v(s_3)
    out = lambda_returns(r, v, torch.tensor([3, 2, 1]), g, lam)
    # horizon 3: R_2 = r_3 + g v_3; R_1 = r_2 + g((1-lam) v_2 + lam R_2); R_0 = r_1 + g((1-lam) v_1 + lam R_1)
    r2 = 3 + g * 30
    r1 = 2 + g * (0.5 * 20 + 0.5 * r2)
    r0 = 1 + g * (0.5 * 10 + 0.5 * r1)
    # horizon 2 bootstraps at s_2: R_1 = r_2 + g v_2; horizon 1 at s_1: R_0 = r_1 + g v_1
    h2_1 = 2 + g * 20
    h2_0 = 1 + g * (0.5 * 10 + 0.5 * h2_1)
    expected = torch.tensor([[r0, h2_0, 1 + g * 10], [r1, h2_1, 0.0], [r2, 0.0, 0.0]])
    torch.testing.assert_close(out, expected)


def test_imagination_horizon_is_the_steps_left_in_the_key_horizon_capped():
    steps_left = torch.tensor([1, 3, 7, 15, 16, 40])
    horizon = imagination_horizon(steps_left, cap=15)
    assert horizon.tolist() == [1, 3, 7, 15, 15, 15]
    mask = horizon_mask(horizon, int(horizon.max()))
    assert mask.shape == (15, 6)
    assert mask.sum(0).tolist() == [1, 3, 7, 15, 15, 15]
    assert mask[:, 1].tolist() == [1, 1, 1] + [0] * 12  # the first steps, not any steps


def test_behavior_imagines_each_start_only_within_its_key_horizon():
    """Changing rewards beyond a start's horizon (but not its bootstrap state) changes nothing for that start."""
    cfg = tiny_config(horizon_cap=4)
    torch.manual_seed(0)
    wm = WorldModel(cfg, FEAT_SHAPE, 4)
    behavior = Behavior(cfg, wm.rssm.feature_dim, 4)
    start = wm.rssm.initial(3)
    start["deter"] = torch.randn(3, cfg.deter)
    steps_left = torch.tensor([2, 9, 1])
    _, _, metrics = behavior.losses(wm, start, steps_left, torch.Generator().manual_seed(0))
    assert metrics["imag_horizon_mean"].item() == pytest.approx((2 + 4 + 1) / 3)
    # returns of a start of horizon 2 depend on r_1, r_2, v(s_2) only
    r = torch.randn(4, 3)
    v = torch.randn(4, 3)
    h = imagination_horizon(steps_left, 4)
    base = lambda_returns(r, v, h, 0.99, 0.95)
    r2, v2 = r.clone(), v.clone()
    r2[2:, 0] += 100.0
    v2[2:, 0] += 100.0
    v2[0, 0] += 100.0  # v(s_1) enters only through (1 - lambda)
    changed = lambda_returns(r2, v2, h, 0.99, 0.95)
    torch.testing.assert_close(changed[1, 0], base[1, 0])
    torch.testing.assert_close(changed[:, 1:], base[:, 1:])


def _spied_imagination(cfg, actor_state: bool):
    """Three imagined steps from a random start with the actor's inputs and the sampled actions recorded:
    (world model, features, start_obs, inputs the actor saw, actions it took)."""
    torch.manual_seed(0)
    wm = WorldModel(cfg, FEAT_SHAPE, 4)
    obs_dim = FEAT_SHAPE[0] * FEAT_SHAPE[1] + PREV_ACTION_DIMS
    width = actor_input_dim(wm.rssm.feature_dim, FEAT_SHAPE, cfg)
    assert width == (wm.rssm.feature_dim if actor_state else 0) + obs_dim
    behavior = Behavior(cfg, wm.rssm.feature_dim, 4, width)
    seen, taken = [], []
    forward, img_step = behavior.actor.forward, wm.rssm.img_step

    def spy_actor(x):
        seen.append(x.detach().clone())
        return forward(x)

    def spy_step(state, action, generator):
        taken.append(action.detach().clone())
        return img_step(state, action, generator)
    behavior.actor.forward, wm.rssm.img_step = spy_actor, spy_step
    start = wm.rssm.initial(2)
    start["deter"] = torch.randn(2, cfg.deter)
    start_obs = torch.randn(2, obs_dim)
    with torch.no_grad():
        features, _ = behavior.imagine(wm, start, 3, torch.Generator().manual_seed(0), start_obs)
    assert len(seen) == 3 and len(taken) == 3
    return wm, features, start_obs, seen, taken


def test_with_actor_obs_imagined_steps_feed_the_actor_the_decoders_tokens_and_the_sampled_action():
    """agent.actor_obs: the actor reads [state, start_obs] at s_0 and [state, decoder(state), xyz of the action
    that led there] at every imagined step after it."""
    wm, features, start_obs, seen, taken = _spied_imagination(tiny_config(feat_standardize=True, actor_obs=True), True)
    torch.testing.assert_close(seen[0], torch.cat([features[0], start_obs], -1))
    width = features.shape[-1]
    for k in (1, 2):
        torch.testing.assert_close(seen[k][:, :width], features[k])
        torch.testing.assert_close(seen[k][:, width:-PREV_ACTION_DIMS], wm.decoder(features[k]).float())
        torch.testing.assert_close(seen[k][:, -PREV_ACTION_DIMS:], taken[k - 1][:, :PREV_ACTION_DIMS])


def test_without_actor_state_the_actor_reads_the_observation_input_alone():
    """agent.actor_state=false: the actor's input is start_obs at s_0 and [decoder(state), xyz of the action] after
    it, without the state's features; set alone it implies the observation input (the actor would read nothing)."""
    cfg = tiny_config(feat_standardize=True, actor_obs=True, actor_state=False)
    wm, features, start_obs, seen, taken = _spied_imagination(cfg, False)
    torch.testing.assert_close(seen[0], start_obs)
    for k in (1, 2):
        torch.testing.assert_close(seen[k][:, :-PREV_ACTION_DIMS], wm.decoder(features[k]).float())
        torch.testing.assert_close(seen[k][:, -PREV_ACTION_DIMS:], taken[k - 1][:, :PREV_ACTION_DIMS])
    assert tiny_config(actor_state=False).actor_reads_obs and not tiny_config().actor_reads_obs


def test_bc_target_for_state_t_is_the_next_action_and_skips_episode_starts():
    """DreamerV2 layout: action[:, t] led to step t, so the expert action for s_t is action[:, t+1]."""
    cfg = tiny_config()
    torch.manual_seed(0)
    actor = Actor(cfg, 6, 4)
    features = torch.randn(4, 1, 6)  # (T, B, F)
    action = torch.tensor([[[0.0, 0, 0, 0], [0.5, -0.5, 0.2, 1], [-0.7, 0.1, 0.9, -1], [0.3, 0.3, -0.3, 1]]])
    is_first = torch.tensor([[True, False, False, True]])  # a new episode starts at t = 3
    is_demo = torch.ones(1, 4, dtype=torch.bool)
    loss, count = bc_loss(actor, features, action, is_demo, is_first)
    assert count.item() == 2  # (s_0 -> a[1]), (s_1 -> a[2]); s_2 -> a[3] crosses the episode boundary
    with torch.no_grad():
        nll = [-actor(features[t, 0]).log_prob(action[0, t + 1]) for t in (0, 1)]
    assert loss.item() == pytest.approx(float(sum(nll) / 2), rel=1e-5)
    is_demo[0, 1] = False  # only demo transitions count
    assert bc_loss(actor, features, action, is_demo, is_first)[1].item() == 0


def test_bc_alone_moves_the_actor_mean_toward_the_expert_actions():
    cfg = tiny_config()
    torch.manual_seed(0)
    actor = Actor(cfg, 6, 4)
    features = torch.randn(9, 4, 6)
    action = torch.rand(4, 9, 4) * 1.6 - 0.8
    is_first = torch.zeros(4, 9, dtype=torch.bool)
    is_demo = torch.ones(4, 9, dtype=torch.bool)
    opt = torch.optim.Adam(actor.parameters(), lr=3e-3)
    target = action[:, 1:].transpose(0, 1)

    def error():
        with torch.no_grad():
            return (actor(features[:-1]).mode() - target).abs().mean().item()

    before = error()
    for _ in range(300):
        loss, _ = bc_loss(actor, features, action, is_demo, is_first)
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert error() < before / 3, (before, error())


def test_truncated_normal_is_a_normalised_density_with_the_right_entropy():
    dist = TruncatedNormal(torch.tensor([0.7]), torch.tensor([0.4]))
    x = torch.linspace(-1, 1, 20001)[:, None]
    density = dist.log_prob(x).exp()
    assert torch.trapz(density, x[:, 0]).item() == pytest.approx(1.0, abs=1e-3)
    many = TruncatedNormal(torch.full((200000, 1), 0.7), torch.full((200000, 1), 0.4))
    s = many.rsample(torch.Generator().manual_seed(0))
    assert s.min() >= -1 and s.max() <= 1
    assert dist.entropy().item() == pytest.approx(-many.log_prob(s).mean().item(), abs=0.01)
    expected_mean = torch.trapz(density * x[:, 0], x[:, 0]).item()
    assert s.mean().item() == pytest.approx(expected_mean, abs=0.005)


def test_to_policy_and_to_sim_round_trip():
    sim = np.array([[0.02, -0.01, 0.0, 1.0], [-0.02, 0.005, 0.015, 0.0]], np.float32)
    a = to_policy(sim, 0.02)
    np.testing.assert_allclose(a, [[1, -0.5, 0, 1], [-1, 0.25, 0.75, -1]])
    np.testing.assert_allclose(to_sim(a, 0.02), sim, atol=1e-7)


@settings(max_examples=300, deadline=None)
@given(arrays(np.float32, 4, elements=st.floats(width=32, allow_nan=True, allow_infinity=True)),
       st.floats(1e-4, 1.0))
def test_to_sim_never_emits_an_out_of_range_action(a, max_delta_m):
    out = to_sim(a, max_delta_m)
    assert out.shape == (4,) and np.isfinite(out).all()
    assert np.all(np.abs(out[:3]) <= np.float32(max_delta_m))
    assert out[3] in (0.0, 1.0)


def test_bc_without_the_truncation_normaliser_is_the_untruncated_normal_nll_and_the_learner_honours_it():
    """agent.bc_truncated_nll=False: the BC term is the Gaussian NLL (the BC baseline's), which differs from the
    truncated one most at the bounds, where the expert's gripper always is."""
    loc, scale = torch.tensor([[0.9, -0.2, 0.0, 0.95]]), torch.tensor([[0.3, 0.2, 0.5, 0.4]])
    x = torch.tensor([[1.0, -0.1, 0.3, 1.0]])
    dist = TruncatedNormal(loc, scale)
    gauss = torch.distributions.Normal(loc, scale).log_prob(x).sum(-1)
    assert dist.log_prob(x, normalised=False).item() == pytest.approx(gauss.item(), abs=1e-5)
    assert dist.log_prob(x).item() == pytest.approx((gauss - dist.mass.log().sum(-1)).item(), abs=1e-5)
    from robohorizon_nodes.act.learner import Learner
    from tests.agent_batches import make_batch

    losses = {}
    for flag in (True, False):
        learner = Learner(tiny_config(bc_truncated_nll=flag), FEAT_SHAPE, seed=0)
        losses[flag] = learner.update(make_batch(seed=0))["bc_loss"]
    assert losses[True] != pytest.approx(losses[False], abs=1e-4)


def _imagination_losses(cfg, steps_left=(5, 5, 5, 2)):
    torch.manual_seed(0)
    wm = WorldModel(cfg, FEAT_SHAPE, 4)
    behavior = Behavior(cfg, wm.rssm.feature_dim, 4)
    start = wm.rssm.initial(len(steps_left))
    start["deter"] = torch.randn(len(steps_left), cfg.deter) * 3
    with torch.no_grad():  # rewards big enough that the returns spread by more than the floor of 1
        wm.reward_head[-1].bias.fill_(3.0)
    out = behavior.losses(wm, start, torch.tensor(steps_left), torch.Generator().manual_seed(0))
    return behavior, out


def test_return_norm_divides_the_actor_objective_by_the_returns_percentile_spread_and_leaves_the_critic():
    """agent.return_norm (decay 0: the spread of this batch alone): actor loss = raw actor loss / max(1, P95 - P5)
    of the imagined lambda-returns; the critic's loss is the raw one."""
    raw_cfg = tiny_config(horizon_cap=5, entropy_scale=0.0)
    _, (raw_actor, raw_critic, raw_metrics) = _imagination_losses(raw_cfg)
    behavior, (actor, critic, metrics) = _imagination_losses(
        tiny_config(horizon_cap=5, entropy_scale=0.0, return_norm=True, return_norm_decay=0.0))
    spread = float(metrics["return_range"])
    assert spread > 1.5, spread   # else the floor hides the division
    torch.testing.assert_close(actor, raw_actor / spread, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(critic, raw_critic)
    assert "return_range" not in raw_metrics and not hasattr(Behavior(raw_cfg, 8, 4), "return_range")
    assert "return_range" in behavior.state_dict()


def test_return_norm_keeps_a_running_spread_from_zero_and_floors_it_at_one():
    cfg = tiny_config(horizon_cap=5, entropy_scale=0.0, return_norm=True, return_norm_decay=0.99)
    raw = tiny_config(horizon_cap=5, entropy_scale=0.0)
    behavior, (actor, _, metrics) = _imagination_losses(cfg)
    _, (raw_actor, _, _) = _imagination_losses(raw)
    assert 0 < float(metrics["return_range"]) < 1          # 1% of one batch's spread: the floor of 1 applies
    torch.testing.assert_close(actor, raw_actor)
    saved = behavior.norm_state()
    behavior.return_range.fill_(7.0)
    behavior.restore_norm_state(saved)                      # a skipped update undoes the running statistics
    assert float(behavior.return_range) == float(saved["return_range"])
