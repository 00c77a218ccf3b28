"""The driver contract (msgs/DRIVER_CONTRACT.md), run against every driver implementation.

To check a new driver, add a factory to DRIVERS: it gets the test's ROS context and returns the started node.
"""

import numpy as np
import pytest

from robohorizon_msgs.msg import MultiViewObservation
from robohorizon_msgs.srv import Reset
from robohorizon_nodes.data.episode import VIEW_NAMES
from robohorizon_nodes.ros import convert
from tests.test_sim_node import Actor


def make_sim_node(context):
    from robohorizon_nodes.nodes.sim_node import SimNode
    return SimNode(context=context), "phone_on_base"


@pytest.fixture(scope="session")
def recorded_demo(tmp_path_factory):
    """Two expert episodes of phone_on_base recorded to MCAP (the playback driver's input)."""
    from robohorizon_nodes.data.mcap_io import write_episodes_mcap
    from robohorizon_nodes.sim.env import rollout_expert
    from robohorizon_nodes.sim.robot import JOINT_NAMES
    from robohorizon_nodes.sim.scene import Scene

    path = tmp_path_factory.mktemp("contract") / "demo.mcap"
    with Scene() as scene:
        episodes = [rollout_expert(scene, "phone_on_base", seed) for seed in (0, 1)]
        write_episodes_mcap(path, episodes, scene.camera_k, joint_names=list(JOINT_NAMES))
    return path


def make_playback_node(context, recording):
    from robohorizon_nodes.nodes.playback_node import PlaybackNode
    from rclpy.parameter import Parameter
    return PlaybackNode(context=context, parameter_overrides=[
        Parameter("recording", Parameter.Type.STRING, str(recording))]), "phone_on_base"


def make_franka_driver_node(context, _recording):
    """The Franka driver against the fake pylibfranka Robot / Gripper and fake camera topics."""
    from rclpy.node import Node

    from robohorizon_nodes.nodes.franka_driver_node import FrankaDriverNode
    from tests.fake_franka import FakeCameras, FakeFranka
    from rclpy.parameter import Parameter

    fake = FakeFranka()
    node = FrankaDriverNode(robot_factory=fake.robot_factory, gripper_factory=fake.gripper_factory, context=context,
                            parameter_overrides=[Parameter("franka.robot_ip", Parameter.Type.STRING, "fake-robot"),
                                                 Parameter("resolution", Parameter.Type.INTEGER, 16)])
    cameras_node = Node("fake_cameras", namespace="/robohorizon", context=context)
    node.fake, node.fake_cameras = fake, FakeCameras(cameras_node, node.cfg.camera_topics)
    close = node.close

    def close_all():
        node.fake_cameras.stop()
        close()
        cameras_node.destroy_node()
    node.close = close_all
    return node, "phone_on_base"


DRIVERS = {"sim_node": lambda ctx, _rec: make_sim_node(ctx), "playback_node": make_playback_node,
           "franka_driver_node": make_franka_driver_node}
# Drivers that publish the privileged task state (a hardware driver publishes none: DRIVER_CONTRACT.md).
WITH_TASK_STATE = {"sim_node", "playback_node"}


@pytest.fixture(params=sorted(DRIVERS))
def driver(request, ros):
    recording = request.getfixturevalue("recorded_demo") if request.param == "playback_node" else None
    node, task = DRIVERS[request.param](ros.context, recording)
    ros.add(node)
    node.contract_name = request.param
    actor = Actor(ros)
    ros.spin_until(lambda: actor.reset_client.service_is_ready() and actor.pub.get_subscription_count() > 0
                   and actor.node.count_publishers("/robohorizon/observation") > 0, what="the driver")
    return node, actor, task


def test_driver_advertises_the_contract_names_and_types(driver):
    node, actor, _ = driver
    ros = actor.ros
    # The graph cache fills by discovery, after the endpoints match: on a loaded machine a name can be missing
    # for a while after the first message could flow, so wait for the names and then check their types.
    ros.spin_until(lambda: {"/robohorizon/observation", "/robohorizon/action"}
                   <= set(dict(actor.node.get_topic_names_and_types()))
                   and "/robohorizon/reset" in dict(actor.node.get_service_names_and_types()),
                   timeout_s=60, what="the contract's names in the ROS graph")
    topics = dict(actor.node.get_topic_names_and_types())
    assert topics["/robohorizon/observation"] == ["robohorizon_msgs/msg/MultiViewObservation"]
    assert topics["/robohorizon/action"] == ["robohorizon_msgs/msg/Action"]
    services = dict(actor.node.get_service_names_and_types())
    assert services["/robohorizon/reset"] == ["robohorizon_msgs/srv/Reset"]


def test_observation_fields_follow_the_contract(driver):
    node, actor, task = driver
    response = actor.reset(task=task, seed=0)
    assert response.ok, response.message
    msg: MultiViewObservation = actor.observations[-1]
    assert msg.step_id == 0 and msg.header.frame_id == "world" and msg.task == task and not msg.done
    sizes = {(getattr(msg, v).height, getattr(msg, v).width, getattr(msg, v).encoding) for v in VIEW_NAMES}
    assert len(sizes) == 1
    h, w, enc = sizes.pop()
    assert h == w and enc == "rgb8"
    assert [c.header.frame_id for c in msg.camera_info] == list(VIEW_NAMES)
    for info in msg.camera_info:
        k = np.asarray(info.k).reshape(3, 3)
        assert k[0, 0] > 0 and k[1, 1] > 0 and k[2, 2] == 1.0 and (info.height, info.width) == (h, w)
    js = msg.joint_state
    assert len(js.name) == len(js.position) == len(js.velocity) == 9
    assert len(msg.state_names) == len(msg.state_values)
    assert (len(msg.state_names) > 0) == (node.contract_name in WITH_TASK_STATE)
    assert msg.header.stamp.sec > 0


def test_each_reset_starts_a_new_episode_at_step_zero(driver):
    _, actor, task = driver
    first = actor.reset(task=task, seed=0).observation
    actor.send([0.0, 0.0, 0.01, 1.0])
    second = actor.reset(task=task, seed=0).observation
    assert second.episode_id == first.episode_id + 1 and second.step_id == 0


def test_one_action_gives_exactly_one_next_observation(driver):
    _, actor, task = driver
    actor.reset(task=task, seed=1)
    n = len(actor.observations)
    obs = actor.send([0.0, 0.0, 0.01, 1.0])
    actor.ros.spin_for(0.3)
    assert len(actor.observations) == n + 1 and obs.step_id == 1


def test_actions_out_of_contract_are_rejected_without_advancing(driver):
    _, actor, task = driver
    reset = actor.reset(task=task, seed=2).observation
    for kwargs in (dict(action=[0.0, 0.0, 0.5, 1.0]), dict(action=[np.nan, 0, 0, 1]),
                   dict(action=[0.0, 0.0, 0.0, 1.0], step_id=5)):
        obs = actor.send(**kwargs)
        assert obs.step_id == 0 and obs.status.startswith("rejected: ")
        assert list(obs.state_values) == list(reset.state_values)          # the world did not move either
        assert list(obs.joint_state.position) == list(reset.joint_state.position)


def test_unknown_task_reset_fails_cleanly(driver):
    _, actor, _ = driver
    response = actor.ros.call(actor.reset_client, Reset.Request(task="no_such_task", seed=0))
    assert not response.ok and "no_such_task" in response.message
