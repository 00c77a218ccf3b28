"""reward_node in-process: ~/generate gates a program on expert demos and saves it; once active, every
observation of that task is answered with a StepReward carrying the same step id and the program's value."""

from __future__ import annotations

import json

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from robohorizon_msgs.msg import MultiViewObservation, StepReward
from robohorizon_msgs.srv import GenerateReward
from robohorizon_nodes import graph_names
from robohorizon_nodes.data.episode import VIEW_NAMES
from robohorizon_nodes.data.episode_store import EpisodeStore
from robohorizon_nodes.nodes.reward_node import RewardNode
from robohorizon_nodes.recognize.label import label_episode
from robohorizon_nodes.ros import convert, qos
from tests.recognize_demos import expert_demos

TASK = "phone_on_base"


def _observation(ep, t: int, episode_id: int = 7) -> MultiViewObservation:
    joints = [f"j{i}" for i in range(ep.joint_pos.shape[1])]
    return convert.observation_to_msg(
        images={v: ep.images[t, i] for i, v in enumerate(VIEW_NAMES)}, joint_names=joints,
        joint_pos=ep.joint_pos[t], joint_vel=ep.joint_vel[t], gripper_opening_m=float(ep.gripper_opening_m[t]),
        gripper_open=bool(ep.gripper_open[t] > 0.5), state=ep.state_dict(t), episode_id=episode_id, step_id=t,
        task=ep.task)


@pytest.fixture
def reward_graph(ros, tmp_path):
    store = EpisodeStore(tmp_path / "demos")
    for ep in expert_demos(TASK):
        store.append(ep)
    node, peer, obs_pub, rewards = _reward_node_and_peer(ros, tmp_path, demo_store=str(tmp_path / "demos"))
    client = peer.create_client(GenerateReward, "/robohorizon/reward_node/generate")
    return node, client, obs_pub, rewards, tmp_path


def _reward_node_and_peer(ros, tmp_path, **params):
    """A reward_node with ``params`` and a peer publishing observations to it and collecting its rewards."""
    node = ros.add(RewardNode(context=ros.context, parameter_overrides=[
        Parameter("run_dir", value=str(tmp_path / "run")), *(Parameter(k, value=v) for k, v in params.items())]))
    peer = ros.add(Node("test_peer", namespace=graph_names.DEFAULT_NAMESPACE, context=ros.context))
    rewards: list[StepReward] = []
    peer.create_subscription(StepReward, graph_names.REWARD_TOPIC, rewards.append, qos.LOCKSTEP)
    obs_pub = peer.create_publisher(MultiViewObservation, graph_names.OBSERVATION_TOPIC, qos.LOCKSTEP)
    ros.spin_until(lambda: obs_pub.get_subscription_count() > 0 and node.reward_pub.get_subscription_count() > 0,
                   what="discovery between reward_node and the test peer")
    return node, peer, obs_pub, rewards


def test_generate_then_rewards_follow_observations_step_by_step(ros, reward_graph):
    node, client, obs_pub, rewards, tmp_path = reward_graph
    ep = expert_demos(TASK)[0]

    obs_pub.publish(_observation(ep, 0))
    ros.spin_for(0.3)
    assert rewards == []                          # no program active yet: nothing published

    response = ros.call(client, GenerateReward.Request(task=TASK, activate=True), timeout_s=60)
    assert response.ok, response.message
    assert response.attempts == 1 and response.backend_used == "offline"
    assert "def reward(state):" in response.program and response.plan.startswith("[Motion Description")
    report = json.loads(response.gate_report)
    assert report["accepted"] and len(report["attempts"][0]["demos"]) == 2
    saved = tmp_path / "run" / TASK
    assert (saved / "reward_program.py").read_text() == response.program
    assert (saved / "plan.txt").is_file() and (saved / "gate_report.json").is_file()

    expected_r, expected_s = label_episode(ep, response.program)
    steps = [0, 10, 40, len(ep) - 1]
    for t in steps:
        obs_pub.publish(_observation(ep, t))
    ros.spin_until(lambda: len(rewards) >= len(steps), timeout_s=10, what="one StepReward per observation")
    assert [r.step_id for r in rewards] == steps
    for r in rewards:
        assert r.episode_id == 7 and r.num_stages == 2 and r.program_sha256 == response.program_sha256
        assert r.reward == pytest.approx(float(expected_r[r.step_id]), rel=1e-6)
        assert r.stage == int(expected_s[r.step_id])
    assert rewards[-1].stage == 2 and rewards[-1].reward > rewards[0].reward


def test_unknown_task_is_refused_with_a_reason(ros, reward_graph):
    node, client, *_ = reward_graph
    response = ros.call(client, GenerateReward.Request(task="juggle_knives", activate=True), timeout_s=10)
    assert not response.ok and "unknown task 'juggle_knives'" in response.message
    assert node.session is None


@pytest.mark.e2e
def test_reward_node_process_generates_on_start_and_rates_observations(node_processes, tmp_path):
    from tests.ros_harness import RosHarness

    run_dir = tmp_path / "run"
    proc = node_processes("node.sh", "reward_node", "--ros-args", "-p", "task:=phone_on_base",
                          "-p", "generate_on_start:=true", "-p", f"run_dir:={run_dir}")
    ros = RosHarness(domain_id=node_processes.domain_id)
    try:
        peer = ros.add(Node("test_peer", namespace=graph_names.DEFAULT_NAMESPACE, context=ros.context))
        rewards: list[StepReward] = []
        peer.create_subscription(StepReward, graph_names.REWARD_TOPIC, rewards.append, qos.LOCKSTEP)
        obs_pub = peer.create_publisher(MultiViewObservation, graph_names.OBSERVATION_TOPIC, qos.LOCKSTEP)
        ros.spin_until(lambda: obs_pub.get_subscription_count() > 0 and peer.count_publishers(
            "/robohorizon/reward") > 0, timeout_s=90, what="reward_node to start")
        ros.spin_until(lambda: (run_dir / TASK / "reward_program.py").is_file(), timeout_s=90,
                       what="the program generated on start")
        ep = expert_demos(TASK)[0]
        ros.spin_for(0.5)
        obs_pub.publish(_observation(ep, len(ep) - 1, episode_id=3))
        ros.spin_until(lambda: bool(rewards), timeout_s=20, what="a StepReward")
        assert rewards[0].step_id == len(ep) - 1 and rewards[0].stage == 2 and rewards[0].episode_id == 3
        expected_r, _ = label_episode(ep, (run_dir / TASK / "reward_program.py").read_text())
        assert rewards[0].reward == pytest.approx(float(expected_r[-1]), rel=1e-6)
        assert proc.alive(), proc.log_text()
    finally:
        ros.close()
    assert proc.stop() == 0, proc.log_text()
    assert json.loads((run_dir / TASK / "gate_report.json").read_text())["accepted"]


def _hardware_observation(episode_id: int, step_id: int) -> MultiViewObservation:
    """What franka_driver_node publishes: no task state."""
    images = {v: np.zeros((16, 16, 3), np.uint8) for v in VIEW_NAMES}
    return convert.observation_to_msg(images=images, joint_names=["j"], joint_pos=np.zeros(1), joint_vel=np.zeros(1),
                                      gripper_opening_m=0.08, gripper_open=True, state={}, episode_id=episode_id,
                                      step_id=step_id, task=TASK)


@pytest.mark.parametrize("success_key", [False, True])
def test_without_task_state_the_node_says_what_a_hardware_run_needs_and_the_success_key_rates_steps(
        ros, tmp_path, success_key):
    from std_srvs.srv import Trigger

    node, peer, obs_pub, rewards = _reward_node_and_peer(ros, tmp_path, success_key=success_key)
    key = peer.create_client(Trigger, "/robohorizon/reward_node/success")
    for step in range(2):
        obs_pub.publish(_hardware_observation(3, step))
    ros.spin_for(0.3)
    assert node.warned_no_state
    pressed = ros.call(key, Trigger.Request())
    obs_pub.publish(_hardware_observation(3, 2))
    obs_pub.publish(_hardware_observation(4, 0))          # the next episode starts unrated again
    ros.spin_for(0.3)
    if not success_key:
        assert not pressed.success and "success_key:=true" in pressed.message and rewards == []
        return
    assert pressed.success and "episode 3 marked a success at step 1" in pressed.message
    assert [(r.episode_id, r.step_id, r.reward, r.stage, r.num_stages) for r in rewards] == [
        (3, 0, 0.0, 0, 1), (3, 1, 0.0, 0, 1), (3, 2, 1.0, 1, 1), (4, 0, 0.0, 0, 1)]
    assert {r.program_sha256 for r in rewards} == {"human_success_key"}
