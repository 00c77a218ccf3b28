"""act/actor_cycle.py: the actor's episode cycle against a fake driver, fake weights and a fake clock (no ROS)."""

from __future__ import annotations

import numpy as np
import pytest

from robohorizon_nodes.act.actor_cycle import ActorCycle, CycleSettings, ResetReply
from robohorizon_nodes.graph.durable_counter import DurableCounter

RES = 8
ACTION = np.array([0.015625, -0.0078125, 0.0, 1.0])   # exact in float32


class Clock:
    def __init__(self):
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


class FakeDriver:
    def __init__(self):
        self.idle, self.accepting = True, True
        self.resets: list[tuple[str, int]] = []
        self.replies: list[ResetReply] = []
        self.actions: list[tuple[list[float], int, int]] = []
        self.failures: list[str] = []

    def ready(self) -> bool:
        return True

    def send_reset(self, task: str, seed: int) -> bool:
        if not self.accepting:
            return False
        self.resets.append((task, seed))
        self.idle = False
        return True

    def poll_reset(self):
        if not self.replies:
            return None
        self.idle = True
        return self.replies.pop(0)

    def reset_failed(self, why: str) -> None:
        self.failures.append(why)

    def publish_action(self, action, episode_id: int, step_id: int) -> None:
        self.actions.append((np.asarray(action).tolist(), episode_id, step_id))


class FakeWeights:
    def __init__(self):
        self.version, self.pending, self.swaps = 0, None, 0

    @property
    def newest(self) -> int:
        return max(self.version, self.pending or 0)

    def swap(self) -> int:
        self.swaps += 1
        if self.pending is not None:
            self.version, self.pending = self.pending, None
        return self.version


class FakePolicy:
    uses_proprio = False

    def __init__(self):
        self.resets, self.calls = 0, 0

    def reset(self) -> None:
        self.resets += 1

    def act(self, feat, explore: bool):
        assert feat.shape == (4, 6)
        self.calls += 1
        return ACTION.astype(np.float32)


class FakeSender:
    def __init__(self):
        self.backpressure, self.pumps = False, 0
        self.shipped = []
        self.spool = []

    def pump(self) -> None:
        self.pumps += 1

    def ship(self, episode, episode_id: int) -> None:
        self.shipped.append((episode_id, episode))


class Log:
    def __init__(self):
        self.lines: list[str] = []

    def info(self, msg: str) -> None:
        self.lines.append(msg)

    warning = info


def encoder(images: np.ndarray) -> np.ndarray:
    assert images.shape[1:] == (RES, RES, 3)
    return np.full((images.shape[0], 4, 6), float(images.mean()), np.float32)


def observation(driver_episode: int, step: int, done: bool = False, res: int = RES) -> dict:
    image = np.full((res, res, 3), step, np.uint8)
    views = {v: image for v in ("front", "left_shoulder", "right_shoulder", "wrist")}
    return {"images": views, "images_array": np.stack(list(views.values())), "joint_pos": np.zeros(9),
            "joint_vel": np.zeros(9), "gripper_opening_m": 0.08, "gripper_open": True, "state": {"x": 0.1 * step},
            "episode_id": driver_episode, "step_id": step, "task": "phone_on_base", "done": done,
            "success": done, "status": ""}


def make(tmp_path, **settings):
    clock, driver, weights, policy, sender, log = Clock(), FakeDriver(), FakeWeights(), FakePolicy(), FakeSender(), Log()
    s = CycleSettings(task="phone_on_base", resolution=RES, max_delta_m=0.02, seed_base=1000,
                      descriptions=("put the phone on its base",), **settings)
    cycle = ActorCycle(s, encoder, policy, driver, weights, DurableCounter(tmp_path / "ids.json"),
                       decode=lambda msg: msg, sender=sender, log=log, clock=clock)
    return cycle, clock, driver, weights, policy, sender, log


def start_episode(cycle, driver, driver_episode: int = 5):
    cycle.tick()
    assert cycle.state == "resetting"
    driver.replies.append(ResetReply(True, "", driver_episode, observation(driver_episode, 0)))
    cycle.tick()
    assert cycle.state == "step"


def test_an_episode_runs_reset_to_shipped_with_rewards_by_step_id_including_one_that_beat_the_reset_reply(tmp_path):
    cycle, clock, driver, weights, policy, sender, log = make(tmp_path)
    cycle.tick()
    assert driver.resets == [("phone_on_base", 1000 + cycle.rec.episode_id)] and weights.swaps == 1
    cycle.on_reward(5, 0, 0.25, 0, "abc")          # step 0's reward before the reset's reply
    driver.replies.append(ResetReply(True, "", 5, observation(5, 0)))
    cycle.tick()
    assert policy.resets == 1 and driver.actions == [(ACTION.tolist(), 5, 0)]
    cycle.on_observation(5, 1, observation(5, 1))
    cycle.on_reward(5, 1, 0.5, 1, "abc")
    cycle.on_observation(5, 2, observation(5, 2, done=True))
    assert cycle.state == "finish" and len(driver.actions) == 2
    cycle.tick()
    assert cycle.state == "finish"                 # step 2's reward is still missing
    cycle.on_reward(5, 2, 1.0, 2, "abc")
    cycle.tick()
    assert cycle.state == "reset" and cycle.counts["episodes"] == 1 and cycle.counts["steps"] == 2
    (eid, episode), = sender.shipped
    np.testing.assert_allclose(episode.reward, [0.25, 0.5, 1.0])
    assert episode.stage.tolist() == [0, 1, 2] and episode.meta["reward_program_sha256"] == "abc"
    assert eid == cycle.rec.episode_id and episode.meta["explore"] is True
    np.testing.assert_allclose(episode.action[0], ACTION)
    assert cycle.returns[-1] == pytest.approx(1.75)


def test_repeats_the_resets_copy_and_other_episodes_observations_are_not_acted_on(tmp_path):
    cycle, clock, driver, *_ = make(tmp_path)
    start_episode(cycle, driver, driver_episode=5)
    cycle.on_observation(5, 0, observation(5, 0))      # the reset's own copy of step 0
    cycle.on_observation(4, 1, observation(4, 1))      # the previous episode's
    cycle.on_observation(5, 2, observation(5, 2))      # one ahead of what was asked
    assert len(driver.actions) == 1 and cycle.counts["rejected_observations"] == 0   # dropped, not tried
    cycle.on_observation(5, 1, observation(5, 1))
    assert [a[2] for a in driver.actions] == [0, 1]


def test_an_unanswered_action_is_resent_with_its_ids_then_the_episode_is_abandoned(tmp_path):
    cycle, clock, driver, *_ = make(tmp_path, step_timeout_s=5.0, max_resends=3)
    start_episode(cycle, driver)
    clock.t += 4.9
    cycle.tick()
    assert len(driver.actions) == 1                   # not yet past the timeout
    for i in range(3):
        clock.t += 5.1
        cycle.tick()
        assert driver.actions[-1] == driver.actions[0] and len(driver.actions) == 2 + i
    clock.t += 5.1
    cycle.tick()
    assert cycle.state == "reset" and cycle.counts["abandoned"] == 1 and len(driver.actions) == 4
    assert any("abandoning" in line for line in cycle.log.lines)


def test_an_episode_missing_rewards_is_not_shipped_after_the_reward_wait(tmp_path):
    cycle, clock, driver, weights, policy, sender, log = make(tmp_path, reward_wait_s=2.0)
    start_episode(cycle, driver)
    cycle.on_observation(5, 1, observation(5, 1, done=True))
    cycle.on_reward(5, 1, 1.0, 1)
    clock.t += 1.9
    cycle.tick()
    assert cycle.state == "finish"
    clock.t += 0.2
    cycle.tick()
    assert cycle.state == "reset" and cycle.counts == {"episodes": 0, "steps": 1, "rejected_observations": 0,
                                                         "abandoned": 0, "no_rewards": 1}
    assert sender.shipped == []


def test_no_episode_starts_under_backpressure_or_before_weights_when_told_to_wait(tmp_path):
    cycle, clock, driver, weights, policy, sender, log = make(tmp_path, wait_for_weights=True)
    cycle.tick()
    assert driver.resets == []                         # initial weights only
    weights.pending = 3
    sender.backpressure = True
    cycle.tick()
    assert driver.resets == [] and sender.pumps == 2
    sender.backpressure = False
    cycle.tick()
    assert len(driver.resets) == 1 and weights.version == 3 and cycle.rec.meta["policy_version"] == 3


def test_a_bad_first_observation_is_rejected_and_the_episode_abandoned_at_the_first_timeout(tmp_path):
    cycle, clock, driver, *_ = make(tmp_path)
    cycle.tick()
    driver.replies.append(ResetReply(True, "", 5, observation(5, 0, res=RES * 2)))
    cycle.tick()
    assert cycle.counts["rejected_observations"] == 1 and driver.actions == []
    clock.t += 5.1
    cycle.tick()
    assert cycle.state == "reset" and cycle.counts["abandoned"] == 1


def test_a_refused_reset_is_reported_to_the_driver_port_and_tried_again(tmp_path):
    cycle, clock, driver, *_ = make(tmp_path)
    cycle.tick()
    driver.replies.append(ResetReply(False, "unknown task"))
    cycle.tick()
    assert cycle.state == "reset" and driver.failures == ["reset refused: unknown task"]
    cycle.tick()
    assert cycle.state == "resetting" and len(driver.resets) == 2
    assert driver.resets[0][1] != driver.resets[1][1]  # a fresh episode id, so a fresh seed


def test_max_episode_steps_ends_an_episode_the_driver_has_not_ended(tmp_path):
    cycle, clock, driver, *_ = make(tmp_path, max_episode_steps=2)
    start_episode(cycle, driver)
    cycle.on_observation(5, 1, observation(5, 1))
    cycle.on_observation(5, 2, observation(5, 2))
    assert cycle.state == "finish" and [a[2] for a in driver.actions] == [0, 1]


def test_weights_swap_mid_episode_only_when_asked(tmp_path):
    cycle, clock, driver, weights, *_ = make(tmp_path, swap_every_steps=2)
    start_episode(cycle, driver)
    swaps = weights.swaps
    cycle.on_observation(5, 1, observation(5, 1))
    assert weights.swaps == swaps
    cycle.on_observation(5, 2, observation(5, 2))
    assert weights.swaps == swaps + 1


@pytest.mark.parametrize("field,value", [("reward_wait_s", 0.0), ("step_timeout_s", -1.0),
                                         ("max_episode_steps", -1), ("max_resends", -1)])
def test_settings_refuse_values_that_would_stall_or_never_end(field, value):
    with pytest.raises(ValueError, match=field):
        CycleSettings(task="phone_on_base", resolution=RES, max_delta_m=0.02, **{field: value})


def test_on_request_no_episode_starts_until_one_is_requested_and_then_with_its_seed_and_mode(tmp_path):
    cycle, clock, driver, weights, policy, sender, log = make(tmp_path, start_on_request=True, keep_features=True,
                                                              extra_meta={"control_hz": 10})
    for _ in range(3):
        cycle.tick()
    assert cycle.state == "reset" and driver.resets == []
    cycle.request(seed=4242, explore=False)
    cycle.tick()
    assert driver.resets == [("phone_on_base", 4242)] and cycle.state == "resetting"
    with pytest.raises(RuntimeError, match="while an episode"):
        cycle.request(seed=1, explore=True)
    driver.replies.append(ResetReply(True, "", 5, observation(5, 0)))
    cycle.tick()
    cycle.on_observation(5, 1, observation(5, 1, done=True))
    cycle.on_reward(5, 0, 0.0, 0)
    cycle.on_reward(5, 1, 1.0, 1)
    cycle.tick()
    (_, episode), = sender.shipped
    assert episode.seed == 4242 and episode.meta["explore"] is False and episode.meta["control_hz"] == 10
    # every observation's front features, the final one's too (encoded though nothing acts on it)
    np.testing.assert_array_equal(cycle.last_front_feat, np.stack([encoder(f[None])[0] for f in episode.images[:, 0]]))
    cycle.tick()
    assert driver.resets == [("phone_on_base", 4242)]          # the request was used up


def test_abandon_gives_up_the_episode_in_flight_and_ships_nothing(tmp_path):
    cycle, clock, driver, weights, policy, sender, log = make(tmp_path)
    start_episode(cycle, driver)
    cycle.abandon("test")
    assert cycle.state == "reset" and cycle.counts["abandoned"] == 1 and sender.shipped == []
    cycle.abandon("again")                                     # nothing in flight: nothing counted
    assert cycle.counts["abandoned"] == 1
