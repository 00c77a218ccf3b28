"""recorder_node in-process: a recording with decimated images (``image_every_n``) is read back by an independent
CDR reader (rosbags: its own MCAP reader, schema parser and CDR decoder, given only the file) and by
mcap-ros2-support, and both see what was published."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from robohorizon_msgs.msg import Action, MultiViewObservation
from robohorizon_nodes import graph_names
from robohorizon_nodes.data.codec import episode_step_observation_fields
from robohorizon_nodes.data.mcap_io import ACTION_TOPIC, OBSERVATION_TOPIC, read_messages
from robohorizon_nodes.nodes.recorder_node import RecorderNode
from robohorizon_nodes.ros import qos
from robohorizon_nodes.ros.convert import action_to_msg, fill_message
from robohorizon_nodes.sim.robot import JOINT_NAMES
from tests.ros_harness import RosHarness, recorder_matched, recorder_written
from tests.test_replay_node import episode  # noqa: F401 (fixture: 12 steps of the phone_on_base expert, 64 px)

EVERY_N = 3
CAMERA_K = np.array([[55.4, 0.0, 32.0], [0.0, 55.4, 32.0], [0.0, 0.0, 1.0]])


def record(ros, out, episode, image_every_n: int) -> list[bytes]:
    """Publish ``episode``'s observations (with the simulator's 15 state names and camera_info) and actions to an
    in-process recorder_node and close its file once every message is written; returns the observations' CDR as
    a second subscriber received it."""
    rec = ros.add(RecorderNode(context=ros.context, parameter_overrides=[
        Parameter("output", value=str(out)), Parameter("image_every_n", value=image_every_n)]))
    peer = ros.add(Node("recorder_test_peer", namespace=graph_names.DEFAULT_NAMESPACE, context=ros.context))
    obs_pub = peer.create_publisher(MultiViewObservation, graph_names.OBSERVATION_TOPIC, qos.LOCKSTEP)
    act_pub = peer.create_publisher(Action, graph_names.ACTION_TOPIC, qos.LOCKSTEP)
    arrived: list[bytes] = []
    peer.create_subscription(MultiViewObservation, graph_names.OBSERVATION_TOPIC, arrived.append, qos.LOCKSTEP,
                             raw=True)
    ros.spin_until(lambda: obs_pub.get_subscription_count() >= 2 and rec.matched_publishers(OBSERVATION_TOPIC) >= 1
                   and rec.matched_publishers(ACTION_TOPIC) >= 1, 60.0,
                   "the recorder to subscribe to observation and action")
    for t in range(len(episode)):
        obs_pub.publish(fill_message(MultiViewObservation(), episode_step_observation_fields(
            episode, t, episode_id=1, joint_names=JOINT_NAMES, stamp_ns=1_000_000 * t,
            camera_k={v: CAMERA_K for v in episode.view_names})))
        if t < len(episode) - 1:
            act_pub.publish(action_to_msg(episode.action[t], episode_id=1, step_id=t))
    ros.spin_until(lambda: rec.recorder.counts.get(OBSERVATION_TOPIC) == len(episode)
                   and rec.recorder.counts.get(ACTION_TOPIC) == len(episode) - 1 and len(arrived) == len(episode),
                   60.0, "every message recorded")
    rec.close()
    return arrived


def read_with_rosbags(path) -> dict[str, list]:
    from rosbags.highlevel import AnyReader

    decoded: dict[str, list] = {}
    with AnyReader([path]) as reader:   # types from the file's ros2msg schemas only
        for connection, _t, raw in reader.messages():
            decoded.setdefault(connection.topic, []).append(reader.deserialize(raw, connection.msgtype))
    return decoded


def test_a_recording_with_decimated_images_decodes_with_an_independent_cdr_reader(ros, tmp_path, episode):
    """Observations whose images the recorder emptied were re-serialised with rclpy, whose buffer is longer than
    the CDR in it (Fast DDS's rmw_serialize reports its size estimate): rosbags refused every one of them."""
    out = tmp_path / "rec.mcap"
    record(ros, out, episode, EVERY_N)
    ours = {topic: [m for t, _ns, m in read_messages(out) if t == topic] for topic in (OBSERVATION_TOPIC, ACTION_TOPIC)}
    for reader, decoded in (("rosbags", read_with_rosbags(out)), ("mcap-ros2-support", ours)):
        observations, actions = decoded[OBSERVATION_TOPIC], decoded[ACTION_TOPIC]
        assert [o.step_id for o in observations] == list(range(len(episode))), reader
        assert [a.step_id for a in actions] == list(range(len(episode) - 1)), reader
        for obs in observations:
            t, kept = obs.step_id, obs.step_id % EVERY_N == 0
            for i, view in enumerate(episode.view_names):
                image = getattr(obs, view)
                if kept:
                    np.testing.assert_array_equal(np.frombuffer(bytes(image.data), np.uint8).reshape(64, 64, 3),
                                                  episode.images[t, i], err_msg=f"{reader} step {t} {view}")
                else:
                    assert (image.height, image.width, image.step, len(image.data)) == (0, 0, 0, 0), (reader, t)
                assert (image.encoding, image.header.frame_id) == ("rgb8", view)
            assert tuple(obs.state_names) == episode.state_names, reader
            np.testing.assert_array_equal(np.asarray(obs.state_values), episode.state[t].astype(np.float64))
            np.testing.assert_array_equal(np.asarray(obs.joint_state.position), episode.joint_pos[t].astype(np.float64))
            assert tuple(obs.joint_state.name) == JOINT_NAMES and len(obs.camera_info) == 4, reader
            np.testing.assert_array_equal(np.asarray(obs.camera_info[0].k), CAMERA_K.ravel())
            assert (obs.task, obs.done) == ("phone_on_base", t == len(episode) - 1), reader


def test_image_steps_are_stored_as_the_bytes_that_arrived(ros, tmp_path, episode):
    from mcap.reader import make_reader

    out = tmp_path / "rec.mcap"
    arrived = record(ros, out, episode, EVERY_N)
    with open(out, "rb") as f:
        stored = [m.data for _s, c, m in make_reader(f).iter_messages() if c.topic == OBSERVATION_TOPIC]
    for t, (wire, kept) in enumerate(zip(arrived, stored)):
        if t % EVERY_N == 0:
            assert kept == bytes(wire), t   # no re-encoding where the pixels stay
        else:   # exactly the pixels less: 64 x 64 x 3 bytes keep the alignment of what follows
            assert len(kept) == len(wire) - 4 * 64 * 64 * 3, t


@pytest.mark.e2e
def test_a_stopped_recorder_writes_the_messages_that_had_already_arrived(ros, tmp_path):
    """run_node's drain after a stop signal: actions delivered to the recorder but not yet taken by its executor
    end up in the file."""
    from rclpy.executors import SingleThreadedExecutor

    from robohorizon_nodes.ros.node_main import drain

    rec = RecorderNode(context=ros.context, parameter_overrides=[Parameter("output", value=str(tmp_path / "r.mcap"))])
    rec_executor = SingleThreadedExecutor(context=ros.context)   # spun only where this test says
    rec_executor.add_node(rec)
    try:
        peer = ros.add(Node("recorder_drain_peer", namespace=graph_names.DEFAULT_NAMESPACE, context=ros.context))
        act_pub = peer.create_publisher(Action, graph_names.ACTION_TOPIC, qos.LOCKSTEP)
        arrived: list[bytes] = []
        peer.create_subscription(Action, graph_names.ACTION_TOPIC, arrived.append, qos.LOCKSTEP, raw=True)

        def subscribed():
            rec_executor.spin_once(timeout_sec=0.01)
            return rec.matched_publishers(ACTION_TOPIC) >= 1 and act_pub.get_subscription_count() >= 2
        ros.spin_until(subscribed, 60.0, "the recorder to subscribe to the action topic")
        for t in range(8):
            act_pub.publish(action_to_msg(np.array([0.01, 0.0, 0.0, 1.0], np.float32), episode_id=1, step_id=t))
        ros.spin_until(lambda: len(arrived) == 8, 60.0, "the actions at a second subscriber")
        assert rec.recorder.counts[ACTION_TOPIC] == 0   # delivered, not yet taken: the stop comes now
        drain(rec_executor, rec, max_s=30.0)
        assert rec.activity() == rec.recorder.counts[ACTION_TOPIC] == 8
    finally:
        rec.close()
        rec_executor.remove_node(rec)
        rec.destroy_node()


def test_a_sim_and_recorder_process_graph_recording_decodes_with_rosbags(node_processes, tmp_path):
    """The graph's own processes: sim_node publishes, recorder_node (image_every_n 2) writes; rosbags reads every
    message of the file, and the observations it decodes are the ones the actor received."""
    from tests.test_sim_node import COMMANDS, Actor

    out = tmp_path / "graph.mcap"
    sim = node_processes("sim_node.sh", "--ros-args", "-p", "task:=phone_on_base")
    rec = node_processes("recorder_node.sh", "--ros-args", "-p", f"output:={out}", "-p", "image_every_n:=2",
                         "-p", "status_every_s:=0.2")
    harness = RosHarness(domain_id=node_processes.domain_id)
    try:
        actor = Actor(harness)
        harness.spin_until(lambda: actor.reset_client.service_is_ready(), timeout_s=60, what="sim_node's reset")
        # The recorder's own side must have matched both publishers: the publishers' counts turn first, and an
        # action sent in between is lost to the file.
        harness.spin_until(lambda: all(recorder_matched(rec.log_text(), topic) >= 1
                                       for topic in (OBSERVATION_TOPIC, ACTION_TOPIC))
                           and actor.pub.get_subscription_count() >= 2, timeout_s=60,
                           what="the recorder to match the observation and action publishers")
        assert actor.reset(seed=4).ok
        for command in COMMANDS:
            actor.send(command)
        harness.spin_until(lambda: len(actor.observations) == len(COMMANDS) + 1, timeout_s=60, what="the episode")
        seen = list(actor.observations)
        # what the actor has seen may still be on its way to the recorder (a loaded machine delays it by seconds)
        harness.spin_until(lambda: recorder_written(rec.log_text(), OBSERVATION_TOPIC) == len(COMMANDS) + 1
                           and recorder_written(rec.log_text(), ACTION_TOPIC) == len(COMMANDS), timeout_s=60,
                           what="the recorder to write the episode")
    finally:
        harness.close()
    assert rec.stop() == 0, rec.log_text()
    assert sim.stop() == 0, sim.log_text()
    decoded = read_with_rosbags(out)
    observations, actions = decoded.get(OBSERVATION_TOPIC, []), decoded.get(ACTION_TOPIC, [])
    assert [o.step_id for o in observations] == list(range(len(COMMANDS) + 1)), rec.log_text()
    assert [a.step_id for a in actions] == list(range(len(COMMANDS))), rec.log_text()
    for received, recorded in zip(seen, observations):
        kept = recorded.step_id % 2 == 0
        assert bytes(recorded.wrist.data) == (bytes(received.wrist.data) if kept else b"")
        assert list(recorded.state_names) == list(received.state_names)
        np.testing.assert_array_equal(np.asarray(recorded.state_values), np.asarray(received.state_values))


def test_a_demos_mcap_decodes_with_rosbags(tmp_path, episode):
    from robohorizon_nodes.data.mcap_io import write_episodes_mcap

    out = tmp_path / "demos.mcap"
    write_episodes_mcap(out, [episode, episode], camera_k={v: CAMERA_K for v in episode.view_names},
                        joint_names=list(JOINT_NAMES))
    decoded = read_with_rosbags(out)
    assert [o.step_id for o in decoded[OBSERVATION_TOPIC]] == list(range(len(episode))) * 2
    assert len(decoded[ACTION_TOPIC]) == 2 * (len(episode) - 1)
    np.testing.assert_array_equal(np.frombuffer(bytes(decoded[OBSERVATION_TOPIC][5].front.data), np.uint8)
                                  .reshape(64, 64, 3), episode.images[5, 0])
