"""The world model (plan/): its config, KL balancing, discrete sampling, is_first resets, and that it can fit a
batch."""

import ast
import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from robohorizon_nodes.act.config import AgentConfig
from robohorizon_nodes.config import from_dict, load_section
from robohorizon_nodes.plan.config import WorldModelConfig
from robohorizon_nodes.plan.rssm import sample_one_hot
from robohorizon_nodes.plan.world_model import WorldModel, categorical_kl, kl_balanced
from tests.agent_batches import FEAT_SHAPE, make_batch, tiny_config

torch.set_num_threads(1)

PLAN_DIR = Path(__file__).resolve().parents[1] / "robohorizon_nodes" / "plan"


def test_a_stored_agent_config_is_one_flat_dict_that_loads_back_with_the_world_models_fields_in_it():
    stored = json.loads(json.dumps(dataclasses.asdict(AgentConfig())))   # as checkpoints and bundles keep it
    assert {f.name for f in dataclasses.fields(WorldModelConfig)} < set(stored)
    assert all(not isinstance(v, dict) for v in stored.values())
    assert from_dict(AgentConfig, stored) == AgentConfig()
    tiny = load_section("agent", preset="tiny")
    assert from_dict(AgentConfig, dataclasses.asdict(tiny)) == tiny


def test_plan_imports_nothing_from_act():
    for path in sorted(PLAN_DIR.glob("*.py")):
        tree = ast.parse(path.read_text())
        modules = [n.module or "" for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
        modules += [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
        assert not [m for m in modules if m.startswith("robohorizon_nodes.act")], path.name


def _tensors(batch):
    return (torch.as_tensor(batch["feat"]), torch.as_tensor(batch["action"]), torch.as_tensor(batch["reward"]),
            torch.as_tensor(batch["is_first"]))


def test_categorical_kl_matches_numpy():
    g = torch.Generator().manual_seed(0)
    q, p = torch.randn(3, 5, 4, generator=g), torch.randn(3, 5, 4, generator=g)
    qp, pp = torch.softmax(q, -1).numpy(), torch.softmax(p, -1).numpy()
    expected = (qp * (np.log(qp) - np.log(pp))).sum((-2, -1))
    np.testing.assert_allclose(categorical_kl(q, p).numpy(), expected, rtol=1e-5)


def test_kl_balancing_matches_its_formula():
    """loss = 0.8 mean(max(KL[sg q || p], free)) + 0.2 mean(max(KL[q || sg p], free)): value and both gradients."""
    g = torch.Generator().manual_seed(1)
    post = torch.randn(6, 4, 4, generator=g, requires_grad=True)
    prior = torch.randn(6, 4, 4, generator=g, requires_grad=True)
    free = float(categorical_kl(post, prior).median().detach())  # some elements clipped, some not
    loss, _ = kl_balanced(post, prior, 0.8, free)
    loss.backward()
    post2 = post.detach().clone().requires_grad_(True)
    prior2 = prior.detach().clone().requires_grad_(True)
    clipped = categorical_kl(post2, prior2).clamp(min=free).mean()
    clipped.backward()
    assert loss.item() == pytest.approx(clipped.item(), rel=1e-6)  # both terms have the same value
    torch.testing.assert_close(prior.grad, 0.8 * prior2.grad)  # the prior learns with weight 0.8
    torch.testing.assert_close(post.grad, 0.2 * post2.grad)  # the posterior is regularised with weight 0.2


def test_inverse_cdf_sampling_matches_the_probabilities():
    logits = torch.tensor([[0.0, 1.0, -1.0, 2.0]]).repeat(20000, 1)
    sample = sample_one_hot(logits, torch.Generator().manual_seed(0))
    assert torch.all(sample.detach().max(-1).values.round() == 1) and torch.allclose(sample.detach().sum(-1), torch.ones(1))
    freq = sample.detach().mean(0)
    torch.testing.assert_close(freq, torch.softmax(logits[0], -1), atol=0.015, rtol=0)
    # straight-through: the gradient of the sample is the gradient of the probabilities
    logits.requires_grad_(True)
    (sample_one_hot(logits, None) * torch.arange(4.0)).sum().backward()
    assert logits.grad.abs().sum() > 0


def test_is_first_resets_the_recurrent_state():
    cfg = tiny_config()
    torch.manual_seed(0)
    model = WorldModel(cfg, FEAT_SHAPE, 4)
    batch = make_batch(batch=2, steps=6)
    batch["is_first"][:, 3] = True
    batch["action"][:, 3] = 0.0
    other = {k: v.copy() for k, v in batch.items()}
    other["feat"][:, :3] += 5.0  # a different first episode must not leak into the second
    other["action"][:, 1:3] *= -1
    embeds = []
    for b in (batch, other):
        feat, action, _, is_first = _tensors(b)
        embed = model.encoder(feat.flatten(0, 1)).view(2, 6, -1).transpose(0, 1)
        post, _ = model.rssm.observe(embed, action.transpose(0, 1), is_first.transpose(0, 1),
                                     torch.Generator().manual_seed(0))
        embeds.append(post["deter"][3:])
    torch.testing.assert_close(embeds[0], embeds[1])


def test_world_model_overfits_a_tiny_batch():
    """Feature reconstruction and reward loss both fall >= 10x on one fixed batch."""
    cfg = tiny_config(wm_lr=3e-3, kl_free_nats=1.0, decoder_units=64)
    torch.manual_seed(0)
    model = WorldModel(cfg, FEAT_SHAPE, 4)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.wm_lr)
    tensors = _tensors(make_batch(batch=4, steps=8))
    g = torch.Generator().manual_seed(0)
    first = None
    for _ in range(400):
        loss, metrics, _ = model.loss(*tensors, generator=g)
        first = first or {k: float(metrics[k].detach()) for k in ("feat_loss", "reward_loss")}
        opt.zero_grad()
        loss.backward()
        opt.step()
    last = {k: float(metrics[k].detach()) for k in ("feat_loss", "reward_loss")}
    assert last["feat_loss"] < first["feat_loss"] / 10, (first, last)
    assert last["reward_loss"] < first["reward_loss"] / 10, (first, last)


def test_feat_standardize_reads_and_reconstructs_tokens_in_standard_units():
    """With agent.feat_standardize a per-dimension affine change of the tokens (scale 40, shift -7) changes neither
    the embedding nor the reconstruction loss of the same initial weights; without it both change."""
    batch = make_batch(batch=4, steps=8)
    scale = np.linspace(0.5, 40.0, FEAT_SHAPE[0] * FEAT_SHAPE[1], dtype=np.float32).reshape(FEAT_SHAPE)
    scaled = dict(batch, feat=batch["feat"] * scale - 7.0)
    for standardize in (True, False):
        out = []
        for b in (batch, scaled):
            torch.manual_seed(0)
            model = WorldModel(tiny_config(feat_standardize=standardize), FEAT_SHAPE, 4)
            _, metrics, _ = model.loss(*_tensors(b), generator=torch.Generator().manual_seed(0))
            with torch.no_grad():
                embed = model.encoder(torch.as_tensor(b["feat"]).flatten(0, 1))
            out.append((float(metrics["feat_loss"]), embed))
        (loss_raw, embed_raw), (loss_scaled, embed_scaled) = out
        if standardize:  # equal up to the norm's eps (1e-3 added to stds of ~0.1-1: measured 0.5% on the loss)
            assert loss_scaled == pytest.approx(loss_raw, rel=0.02)
            torch.testing.assert_close(embed_scaled, embed_raw, rtol=0.02, atol=0.02)
        else:
            assert loss_scaled > 10 * loss_raw
            assert (embed_scaled - embed_raw).abs().max() > 0.1
