"""The one-process Collector runs the actor loop actor_node runs (act/actor_cycle.py) over an in-process env: each
``step()`` is one env step, the policy acts on observation k at the k-th call (the training loop updates the policy
between calls), the episode matches the env stepped by hand, rewards arrive by step id, and the loop's states are
the cycle's. Real PyBullet env at 16 px, a deterministic fake encoder, scripted policies.
"""

from __future__ import annotations

import numpy as np
import pytest

from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.episode import VIEW_NAMES
from robohorizon_nodes.sim.env import RoboHorizonEnv
from robohorizon_nodes.train.collect import Collector
from robohorizon_nodes.train.reference_policies import ScriptedExpertPolicy

TASK = "phone_on_base"


def small_env():
    return RoboHorizonEnv(TASK, load_section("sim", preset="cpu", overrides={"resolution": 16}))


def encoder(images):
    """(N, 2, 3) features: the mean colour of each half of each frame."""
    n, h, w, _ = images.shape
    return images.reshape(n, 2, h // 2, w, 3).mean(axis=(2, 3)).astype(np.float32) / 255.0


class CallPolicy:
    """Acts on what it is told between calls: ``bias`` is set by the test before each ``step()``, and the action
    it returns carries it, so the episode shows at which call each action was taken. Records its feature input."""

    def __init__(self):
        self.bias, self.feats, self.resets = 0.0, [], 0

    def reset(self):
        self.resets += 1

    def act(self, feat, explore):
        self.feats.append(np.array(feat))
        return np.array([0.001 * self.bias, 0.0, -0.002, 1.0], np.float32)


class RandomPolicy:
    def __init__(self, seed):
        self.rng = np.random.default_rng(seed)

    def reset(self):
        pass

    def act(self, feat, explore):
        return np.array([*self.rng.uniform(-0.02, 0.02, 3), float(self.rng.random() > 0.5)], np.float32)


def by_hand(env, seed, policy, max_steps):
    """The episode's arrays from stepping the env directly with ``policy`` (the reference the loop must equal)."""
    obs, _ = env.reset(seed=seed)
    o = env.last_observation
    images, states, stages, actions = [o.image_stack()], [o.task_state], [o.stage], []
    policy.reset()
    for _ in range(max_steps):
        a = policy.act(encoder(obs["front"][None])[0], explore=True)
        obs, _, terminated, truncated, _ = env.step(a)
        o = env.last_observation
        actions.append(a)
        images.append(o.image_stack())
        states.append(o.task_state)
        stages.append(o.stage)
        if terminated or truncated:
            break
    return np.stack(images), states, np.array(stages, np.int16), np.stack(actions)


def test_the_episode_equals_the_env_stepped_by_hand_with_rewards_by_step_id():
    seen = []

    def rewards(names, state):
        seen.append((tuple(names), state.copy()))
        return state[:, 0] * 10.0 + np.arange(len(state))

    env = small_env()
    try:
        collector = Collector(env, encoder, RandomPolicy(3), rewards=rewards, max_steps=15)
        episode = collector.run_episode(seed=1_000_004, explore=True)
        images, states, stages, actions = by_hand(env, 1_000_004, RandomPolicy(3), 15)
    finally:
        env.close()
    assert len(episode) == 16 and episode.seed == 1_000_004
    np.testing.assert_array_equal(episode.images, images)
    np.testing.assert_array_equal(episode.action[:-1], actions)
    np.testing.assert_array_equal(episode.action[-1], np.zeros(4, np.float32))
    names = episode.state_names
    np.testing.assert_array_equal(episode.state, np.array([[s[n] for n in names] for s in states], np.float32))
    np.testing.assert_array_equal(episode.stage, stages)            # the env's stages, not the rewards'
    # one call for the whole episode, on exactly the states the episode holds; its values land on their step ids
    assert len(seen) == 1 and seen[0][0] == names
    np.testing.assert_array_equal(seen[0][1], episode.state)
    np.testing.assert_array_equal(episode.reward, (episode.state[:, 0] * 10.0 + np.arange(16)).astype(np.float32))
    assert episode.meta["source"] == "policy" and episode.meta["explore"] is True
    assert episode.meta["control_hz"] == env.cfg.control_hz and episode.images.shape[1:] == (len(VIEW_NAMES), 16, 16, 3)
    # the clean front features of every observation, the last one's too, for the replay's cache
    np.testing.assert_array_equal(collector.last_front_feat, encoder(episode.images[:, 0]))


def test_each_step_is_one_env_step_and_the_policy_acts_at_that_call():
    """The training loop updates the policy between step() calls; action k must be the policy as it was at call k
    (a loop that acted on observation k + 1 as soon as the env gave it would use call k's policy for it)."""
    env = small_env()
    try:
        policy = CallPolicy()
        collector = Collector(env, encoder, policy, max_steps=6)
        collector.start(seed=1_000_000, explore=False)
        assert collector.active and policy.feats == []               # start() resets; nothing acted on yet
        episode, calls = None, 0
        while episode is None:
            policy.bias = calls + 1.0
            episode = collector.step()
            calls += 1
            assert len(policy.feats) == calls                       # one action per call
            assert env.scene.step_id == calls                       # one env step per call
    finally:
        env.close()
    assert calls == 6 and len(episode) == 7 and policy.resets == 1 and not collector.active
    np.testing.assert_allclose(episode.action[:-1, 0], 0.001 * np.arange(1, 7), rtol=0, atol=1e-9)
    # the features each action was taken on are those of the observation it follows
    np.testing.assert_array_equal(np.stack(policy.feats), encoder(episode.images[:-1, 0]))
    assert episode.meta["explore"] is False and float(episode.reward.sum()) == 0.0   # no rewards callable: zeros


def test_start_while_an_episode_runs_abandons_it_and_starts_afresh():
    env = small_env()
    try:
        collector = Collector(env, encoder, RandomPolicy(0), max_steps=4)
        collector.start(seed=1_000_001, explore=True)
        collector.step()
        collector.step()
        episode = collector.run_episode(seed=1_000_002, explore=True)
        assert collector.cycle.counts["abandoned"] == 1 and collector.cycle.counts["episodes"] == 1
        assert len(episode) == 5 and episode.seed == 1_000_002
    finally:
        env.close()


def test_the_env_ending_the_episode_ends_it_before_max_steps():
    """A truncating env (the task's step limit) ends the episode on the step it says so."""
    env = small_env()
    try:
        collector = Collector(env, encoder, RandomPolicy(1), max_steps=10_000)
        collector.start(seed=1_000_003, explore=True)
        limit = env.scene.max_steps
        steps = 0
        while collector.step() is None:
            steps += 1
            assert steps < limit
        assert steps + 1 == limit == collector.step_limit
    finally:
        env.close()


def test_a_rewards_callable_of_the_wrong_length_is_refused():
    env = small_env()
    try:
        collector = Collector(env, encoder, RandomPolicy(0), rewards=lambda names, state: np.zeros(3), max_steps=5)
        with pytest.raises(ValueError, match="rewards returned shape"):
            collector.run_episode(seed=1_000_000, explore=True)
    finally:
        env.close()


def test_step_before_start_is_refused():
    env = small_env()
    try:
        with pytest.raises(RuntimeError, match="before start"):
            Collector(env, encoder, RandomPolicy(0)).step()
    finally:
        env.close()


class StageRecordingEnv(RoboHorizonEnv):
    """The env, recording the completed stages it reports at every reset and step."""

    def reset(self, **kw):
        obs, info = super().reset(**kw)
        self.stages = [info["stage"]]
        return obs, info

    def step(self, action):
        out = super().step(action)
        self.stages.append(out[-1]["stage"])
        return out


def test_stages_are_the_envs_when_the_expert_completes_them():
    env = StageRecordingEnv(TASK, load_section("sim", preset="cpu", overrides={"resolution": 16}))
    try:
        episode = Collector(env, encoder, ScriptedExpertPolicy(env)).run_episode(seed=1_000_000, explore=False)
    finally:
        env.close()
    assert episode.stage.max() >= 1, "the expert must complete a stage for the check to say anything"
    np.testing.assert_array_equal(episode.stage, np.array(env.stages, np.int16))
