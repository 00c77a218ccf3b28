"""The one control step (act/control_step.py) the Collector and actor_node share: proprioception reaches a policy
that reads it, from the step's own joints; a policy that does not read it gets none; a bad action is refused."""

import numpy as np
import pytest
import torch

from robohorizon_nodes.act.control_step import act, encode_front
from robohorizon_nodes.act.learner import Learner
from robohorizon_nodes.act.policy import Policy
from robohorizon_nodes.data.episode import JOINT_DIM
from tests.agent_batches import FEAT_SHAPE, make_batch, tiny_config

torch.set_num_threads(1)


class Recording:
    """A policy stub that records what it was given."""

    def __init__(self, uses_proprio: bool, action=(0.0, 0.0, 0.0, 1.0)):
        self.uses_proprio, self.action, self.calls = uses_proprio, action, []

    def act(self, feat, explore, **inputs):
        self.calls.append((feat, explore, inputs))
        return np.asarray(self.action)


def test_a_proprio_policy_gets_this_steps_joints_and_finger_gap():
    joints = np.arange(JOINT_DIM, dtype=np.float64) / 10
    policy = Recording(uses_proprio=True)
    act(policy, np.zeros(FEAT_SHAPE, np.float32), True, joints, 0.031)
    (_, explore, inputs), = policy.calls
    assert explore is True
    np.testing.assert_allclose(inputs["proprio"], np.append(joints, 0.031), rtol=0, atol=1e-7)
    assert inputs["proprio"].dtype == np.float32


def test_a_policy_without_proprio_gets_only_features():
    policy = Recording(uses_proprio=False)
    act(policy, np.zeros(FEAT_SHAPE, np.float32), False, np.zeros(JOINT_DIM), 0.0)
    assert policy.calls[0][2] == {}


def test_the_real_proprio_policy_acts_through_the_control_step_and_its_state_depends_on_the_joints():
    learner = Learner(tiny_config(proprio=True), FEAT_SHAPE, seed=0)
    policy = Policy(learner.cfg, FEAT_SHAPE, max_delta_m=0.02)
    policy.load_weights(learner.export_policy())
    feat = make_batch()["feat"][0, 0]
    logits = []
    for value in (0.0, 3.0):
        policy.reset()
        action = act(policy, feat, False, np.full(JOINT_DIM, value), value)
        assert action.shape == (4,) and action.dtype == np.float32
        logits.append(policy.state["logits"].clone())
    assert not torch.equal(*logits)


@pytest.mark.parametrize("bad, match", [((0.0, 0.0, 1.0), "shape"), ((0.0, np.nan, 0.0, 1.0), "non-finite")])
def test_a_bad_action_is_refused_before_it_reaches_a_driver(bad, match):
    with pytest.raises(ValueError, match=match):
        act(Recording(False, bad), np.zeros(FEAT_SHAPE, np.float32), False, np.zeros(JOINT_DIM), 0.0)


def test_encode_front_feeds_one_image_as_a_batch_of_one():
    seen = []

    def encoder(batch):
        seen.append(batch.shape)
        return np.ones((len(batch), *FEAT_SHAPE), np.float32)

    assert encode_front(encoder, np.zeros((16, 16, 3), np.uint8)).shape == FEAT_SHAPE
    assert seen == [(1, 16, 16, 3)]
    with pytest.raises(ValueError, match="H, W, 3"):
        encode_front(encoder, np.zeros((1, 16, 16, 3), np.uint8))
