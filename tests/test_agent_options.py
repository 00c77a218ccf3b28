"""Opt-in agent options: proprioception (agent.proprio) reaches the world model and the policy and changes nothing
when off; torch.compile (agent.compile) runs and gives the eager losses."""

import time

import numpy as np
import pytest
import torch

from robohorizon_nodes.act.learner import Learner
from robohorizon_nodes.act.policy import Policy
from robohorizon_nodes.data.episode import PROPRIO_DIM
from tests.agent_batches import FEAT_SHAPE, make_batch, tiny_config

torch.set_num_threads(1)
LOSSES = ("wm_loss", "feat_loss", "reward_loss", "kl", "actor_loss", "critic_loss", "bc_loss")


def with_proprio(batch: dict, value: float | None = None, seed: int = 0) -> dict:
    b, t = batch["reward"].shape
    proprio = np.random.default_rng(seed).normal(size=(b, t, PROPRIO_DIM)).astype(np.float32)
    return {**batch, "proprio": proprio if value is None else np.full_like(proprio, value)}


def test_proprio_reaches_the_world_model_loss_and_its_input_width():
    learner = Learner(tiny_config(proprio=True), FEAT_SHAPE, seed=0)
    plain = Learner(tiny_config(), FEAT_SHAPE, seed=0)
    assert (learner.world_model.rssm.obs_out[0].in_features
            == plain.world_model.rssm.obs_out[0].in_features + PROPRIO_DIM)
    batch = make_batch()
    wm = learner.world_model
    args = [torch.as_tensor(batch[k]) for k in ("feat", "action", "reward", "is_first")]
    losses = [float(wm.loss(*args, torch.Generator().manual_seed(0), torch.as_tensor(with_proprio(batch, v)[
        "proprio"]))[0]) for v in (0.0, 2.0)]
    assert losses[0] != losses[1]
    metrics = learner.update(with_proprio(batch))
    assert metrics["skipped_updates"] == 0 and np.isfinite(metrics["wm_loss"])
    with pytest.raises(ValueError, match="'proprio'"):
        learner.update(batch)                                     # on, but the batch has none


def test_proprio_reaches_the_policy_state():
    learner = Learner(tiny_config(proprio=True), FEAT_SHAPE, seed=0)
    policy = Policy(learner.cfg, FEAT_SHAPE, max_delta_m=0.02)
    policy.load_weights(learner.export_policy())
    assert policy.uses_proprio
    feat = make_batch()["feat"][0, 0]
    logits = []
    for value in (0.0, 3.0):
        policy.reset()
        policy.act(feat, explore=False, proprio=np.full(PROPRIO_DIM, value, np.float32))
        logits.append(policy.state["logits"].clone())
    assert not torch.equal(*logits)
    with pytest.raises(ValueError, match="proprio"):
        policy.act(feat, explore=False)


def test_with_proprio_off_an_extra_proprio_key_changes_nothing():
    batches = [make_batch(seed=i) for i in range(3)]
    a = Learner(tiny_config(), FEAT_SHAPE, seed=2)
    b = Learner(tiny_config(), FEAT_SHAPE, seed=2)
    assert not Policy(tiny_config(), FEAT_SHAPE, 0.02).uses_proprio
    assert ([[a.update(x)[k] for k in LOSSES] for x in batches]
            == [[b.update(with_proprio(x, seed=i))[k] for k in LOSSES] for i, x in enumerate(batches)])


@pytest.mark.slow
def test_compile_runs_and_gives_the_eager_losses():
    """torch.compile works on this CPU wheel (inductor + g++; measured: first update ~1-2 min at tiny sizes)."""
    batches = [make_batch(seed=i) for i in range(3)]
    eager = Learner(tiny_config(), FEAT_SHAPE, seed=1)
    compiled = Learner(tiny_config(compile=True), FEAT_SHAPE, seed=1)
    assert compiled._compiled is not None and eager._compiled is None
    t0 = time.monotonic()
    got = [[compiled.update(x)[k] for k in LOSSES] for x in batches]
    print(f"3 compiled updates incl. compilation: {time.monotonic() - t0:.1f} s")
    want = [[eager.update(x)[k] for k in LOSSES] for x in batches]
    np.testing.assert_allclose(got, want, rtol=1e-3, atol=1e-4)
    assert compiled.skipped_updates == 0

