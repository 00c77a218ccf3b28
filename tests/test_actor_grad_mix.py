"""benchmarks/actor_grad_mix.py: the actor's two gradients come from the learner's own update with nothing
stepped and every running statistic put back, so the same call gives the same gradient, the weights stay as they
were, and the BC gradient found as a difference is linear in its weight."""

from __future__ import annotations

import importlib.util

import torch

from robohorizon_nodes.act.learner import Learner
from tests.agent_batches import FEAT_SHAPE, make_batch, tiny_config
from tests.ros_harness import ROOT

_spec = importlib.util.spec_from_file_location("actor_grad_mix", ROOT / "benchmarks" / "actor_grad_mix.py")
actor_grad_mix = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(actor_grad_mix)


def _learner() -> Learner:
    learner = Learner(tiny_config(feat_standardize=True, actor_obs=True, bc_scale=1000), FEAT_SHAPE, seed=0)
    for i in range(3):   # moved running statistics and optimiser state, as a trained run has them
        learner.update(make_batch(seed=10 + i))
    return learner


def test_the_gradients_repeat_and_nothing_trains():
    torch.manual_seed(0)
    learner = _learner()
    before = {k: v.clone() for k, v in learner.world_model.state_dict().items()}
    actor_before = [p.detach().clone() for p in learner.behavior.actor.parameters()]
    updates = learner.updates
    batch = make_batch(seed=99, demo=True)
    state = learner.generator.get_state()
    g0 = actor_grad_mix.actor_gradient(learner, batch, 0.0, state)
    g0_again = actor_grad_mix.actor_gradient(learner, batch, 0.0, state)
    assert torch.allclose(g0, g0_again, rtol=1e-5, atol=1e-7)
    assert float(g0.norm()) > 0
    for k, v in learner.world_model.state_dict().items():
        assert torch.equal(v, before[k]), k      # the encoder's running moments included
    for p, q in zip(learner.behavior.actor.parameters(), actor_before):
        assert torch.equal(p, q)
    assert learner.updates == updates


def test_the_bc_gradient_is_linear_in_its_weight():
    learner = _learner()
    batch = make_batch(seed=7, demo=True)
    state = learner.generator.get_state()
    g0 = actor_grad_mix.actor_gradient(learner, batch, 0.0, state)
    g1 = actor_grad_mix.actor_gradient(learner, batch, 1.0, state)
    g3 = actor_grad_mix.actor_gradient(learner, batch, 3.0, state)
    g_bc = g1 - g0
    assert float(g_bc.norm()) > 0
    assert torch.allclose(g3 - g0, 3 * g_bc, rtol=1e-3, atol=1e-5 * float(g_bc.abs().max()))
