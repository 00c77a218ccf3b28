"""End-to-end: real sim_node and recorder_node processes started through launch_scripts/, driven from the test,
the recording finalised on SIGINT and read back with the standard MCAP reader."""

import numpy as np
import pytest

from robohorizon_nodes.data.mcap_io import read_messages
from robohorizon_nodes.recognize.contract import RewardProgram
from robohorizon_nodes.recognize.sandbox import run_reward_program
from robohorizon_nodes.ros import convert
from tests.ros_harness import RosHarness, recorder_matched, recorder_written
from tests.test_sim_node import COMMANDS, Actor, assert_gripper_follows

pytestmark = pytest.mark.e2e


def test_sim_and_recorder_processes_record_a_lockstep_episode(node_processes, tmp_path):
    out = tmp_path / "run.mcap"
    sim = node_processes("sim_node.sh", "--ros-args", "-p", "task:=phone_on_base")
    rec = node_processes("recorder_node.sh", "--ros-args", "-p", f"output:={out}", "-p", "status_every_s:=0.2")
    ros = RosHarness(domain_id=node_processes.domain_id)
    try:
        actor = Actor(ros)
        ros.spin_until(lambda: actor.reset_client.service_is_ready(), timeout_s=60, what="sim_node's reset service")
        # the recorder subscribes once the topics exist: wait until its own side has matched the publisher of both
        # lock-step topics (sim on observation, the test actor on action), else early messages are lost
        ros.spin_until(lambda: recorder_matched(rec.log_text(), "/robohorizon/observation") >= 1
                       and recorder_matched(rec.log_text(), "/robohorizon/action") >= 1
                       and actor.pub.get_subscription_count() >= 2, timeout_s=60,
                       what="the recorder to match observation and action")
        assert actor.reset(seed=4).ok
        for command in COMMANDS:
            actor.send(command)
        ros.spin_until(lambda: recorder_written(rec.log_text(), "/robohorizon/observation") == 6
                       and recorder_written(rec.log_text(), "/robohorizon/action") == 5, timeout_s=60,
                       what="the recorder to write the episode")
        seen = list(actor.observations)
        assert sim.alive() and rec.alive(), sim.log_text() + rec.log_text()
    finally:
        ros.close()
    assert rec.stop() == 0, rec.log_text()
    assert sim.stop() == 0, sim.log_text()
    obs = [m for _, _, m in read_messages(out, ["/robohorizon/observation"])]
    acts = [m for _, _, m in read_messages(out, ["/robohorizon/action"])]
    assert [m.step_id for m in obs] == list(range(6)), rec.log_text()
    assert [m.step_id for m in acts] == list(range(5))
    # Contents, not only sequences: the recorded actions are the ones sent, the recorded observations the ones the
    # actor received, and the arm moved by what the actions commanded.
    for sent, recorded in zip(COMMANDS, acts):
        np.testing.assert_array_equal(convert.msg_to_action(recorded), sent)
        assert recorded.yaw_delta_rad == 0.0 and recorded.episode_id == obs[0].episode_id
    assert [m.step_id for m in seen] == list(range(6))
    for received, recorded in zip(seen, obs):
        assert list(recorded.state_names) == list(received.state_names)
        np.testing.assert_array_equal(recorded.state_values, received.state_values)
        assert bytes(recorded.front.data) == bytes(received.front.data)
    assert_gripper_follows(obs[0], obs[1:])
    img = np.frombuffer(bytes(obs[-1].wrist.data), np.uint8).reshape(64, 64, 3)
    assert img.std() > 5
    assert "closed" in rec.log_text() and "/robohorizon/observation: 6" in rec.log_text()


def test_sim_reward_and_recorder_processes_form_one_graph(node_processes, tmp_path):
    """sim_node -> observation -> reward_node -> reward, everything recorded: the Recognize stage on the graph."""
    out, run_dir = tmp_path / "graph.mcap", tmp_path / "reward_run"
    node_processes("sim_node.sh", "--ros-args", "-p", "task:=phone_on_base")
    reward = node_processes("reward_node.sh", "--ros-args", "-p", "task:=phone_on_base",
                            "-p", "generate_on_start:=true", "-p", f"run_dir:={run_dir}")
    rec = node_processes("recorder_node.sh", "--ros-args", "-p", f"output:={out}", "-p", "status_every_s:=0.2")
    ros = RosHarness(domain_id=node_processes.domain_id)
    try:
        actor = Actor(ros)
        ros.spin_until(lambda: (run_dir / "phone_on_base" / "reward_program.py").is_file(), timeout_s=120,
                       what="reward_node to generate and gate its program")
        ros.spin_until(lambda: actor.reset_client.service_is_ready()
                       and actor.node.count_subscribers("/robohorizon/observation") >= 3   # actor, reward, recorder
                       and actor.node.count_subscribers("/robohorizon/action") >= 2        # sim, recorder
                       and actor.node.count_subscribers("/robohorizon/reward") >= 1        # recorder
                       and all(recorder_matched(rec.log_text(), f"/robohorizon/{t}") >= 1
                               for t in ("observation", "action", "reward")),
                       timeout_s=60, what="the graph to connect")
        assert actor.reset(seed=0).ok
        for _ in range(4):
            actor.send([0.0, 0.0, -0.01, 1.0])
        ros.spin_until(lambda: all(recorder_written(rec.log_text(), f"/robohorizon/{t}") == n
                                   for t, n in (("observation", 5), ("action", 4), ("reward", 5))), timeout_s=60,
                       what="the recorder to write the episode and its rewards")
        assert reward.alive(), reward.log_text()
    finally:
        ros.close()
    assert rec.stop() == 0, rec.log_text()
    rewards = [m for _, _, m in read_messages(out, ["/robohorizon/reward"])]
    obs = [m for _, _, m in read_messages(out, ["/robohorizon/observation"])]
    assert [m.step_id for m in rewards] == list(range(5)), rec.log_text()
    assert [m.step_id for m in obs] == list(range(5))
    assert all(m.stage == 0 and m.num_stages == 2 for m in rewards)
    program = (run_dir / "phone_on_base" / "reward_program.py").read_text()
    assert {m.program_sha256 for m in rewards} == {RewardProgram(program).sha256}
    # Each recorded reward is the saved program evaluated on that step's recorded state (float32 on the wire).
    names = list(obs[0].state_names)
    result = run_reward_program(program, [(names, np.array([m.state_values for m in obs]))], cpu_seconds=5,
                                memory_mb=512, timeout_s=20.0)
    assert result.ok, result.error
    np.testing.assert_array_equal([m.reward for m in rewards], result.rewards[0].astype(np.float32))
    np.testing.assert_array_equal([m.stage for m in rewards], result.stages[0])
    assert len(set(result.rewards[0].round(6))) > 1, "the gripper moved, so the approach reward must change"
