"""franka_driver_node against the fake pylibfranka Robot / Gripper: every bad input on the hardware path is
rejected with its reason and moves nothing; libfranka errors stop the arm, are published and logged, and the node
still serves Reset. (The contract itself: tests/test_driver_contract.py, parametrised over this driver too.)"""

from __future__ import annotations

import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node
from rclpy.parameter import Parameter

from robohorizon_nodes.ros import qos
from tests.fake_franka import FakeCameras, FakeFranka
from tests.test_sim_node import Actor


def _params(**values) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in values.items()]


@pytest.fixture
def make_driver(ros):
    made = []

    def make(fake: FakeFranka | None = None, **franka):
        from robohorizon_nodes.nodes.franka_driver_node import FrankaDriverNode

        fake = fake or FakeFranka()
        overrides = _params(**{"resolution": 16, "franka.robot_ip": "fake-robot",
                               **{f"franka.{k}": v for k, v in franka.items()}})
        node = ros.add(FrankaDriverNode(robot_factory=fake.robot_factory, gripper_factory=fake.gripper_factory,
                                        context=ros.context, parameter_overrides=overrides))
        peer = ros.add(Node("franka_test_peer", namespace="/robohorizon", context=ros.context))
        cameras = FakeCameras(peer, node.cfg.camera_topics)
        made.append(cameras)
        statuses: list[DiagnosticStatus] = []
        peer.create_subscription(DiagnosticStatus, "driver_status", statuses.append, qos.LATCHED)
        actor = Actor(ros)
        ros.spin_until(lambda: actor.reset_client.service_is_ready() and actor.pub.get_subscription_count() > 0,
                       what="the driver")
        return node, fake, cameras, actor, statuses

    yield make
    for cameras in made:
        cameras.stop()


def _commands_after(fake, n):
    return [c for c in fake.commands[n:]]


def test_reset_homes_the_arm_reports_the_task_and_publishes_no_task_state(make_driver):
    node, fake, _, actor, _ = make_driver()
    response = actor.reset(task="stack_wine", seed=3)
    assert response.ok and "task stack_wine" in response.message and "by hand or script" in response.message
    obs = response.observation
    assert obs.task == "stack_wine" and list(obs.state_names) == [] and list(obs.state_values) == []
    assert np.allclose(fake.q, node.cfg.home_joint_pos_rad) and fake.width == pytest.approx(0.08)
    assert obs.front.height == 16 and obs.front.encoding == "rgb8"
    front = np.frombuffer(bytes(obs.front.data), np.uint8).reshape(16, 16, 3)
    assert np.all(front[:, :, 2] == 200) and np.all(front[:, :, 0] == 0)   # bgr8 -> rgb8, the centre crop


@pytest.mark.parametrize("action,reason", [
    ([0.0, 0.0, 0.05, 1.0], "displacement beyond max_delta_m=0.02"),
    ([np.nan, 0.0, 0.0, 1.0], "non-finite action"),
])
def test_out_of_contract_actions_are_rejected_and_nothing_moves(make_driver, action, reason):
    _, fake, _, actor, _ = make_driver()
    actor.reset(seed=0)
    n = len(fake.commands)
    obs = actor.send(action)
    assert obs.step_id == 0 and obs.status.startswith("rejected: ") and reason in obs.status
    assert _commands_after(fake, n) == []


def test_an_action_beyond_the_workspace_is_rejected_with_its_reason(make_driver):
    # home z is 0.30 m above the base; a 0.255 m floor leaves room for two 0.02 m steps down, not three
    node, fake, _, actor, _ = make_driver(workspace_low_m=[0.25, -0.35, 0.255])
    actor.reset(seed=0)
    for _ in range(2):
        assert actor.send([0.0, 0.0, -0.02, 1.0]).status == ""
    n = len(fake.commands)
    obs = actor.send([0.0, 0.0, -0.02, 1.0])
    assert obs.step_id == 2 and "rejected: target leaves the workspace" in obs.status and "z=0.240 m" in obs.status
    assert _commands_after(fake, n) == []
    assert actor.send([0.01, 0.0, 0.0, 1.0]).step_id == 3         # a step inside is accepted again


def test_a_stale_camera_frame_rejects_the_step_until_frames_are_fresh(make_driver):
    node, fake, cameras, actor, _ = make_driver(camera_tolerance_s=0.2)
    actor.reset(seed=0)
    cameras.pause()
    actor.ros.spin_for(0.5)
    n = len(fake.commands)
    obs = actor.send([0.01, 0.0, 0.0, 1.0])
    assert obs.step_id == 0 and "rejected: stale frame from camera" in obs.status and "tolerance 0.200 s" in obs.status
    assert _commands_after(fake, n) == []
    cameras.resume()
    actor.ros.spin_for(0.2)
    assert actor.send([0.01, 0.0, 0.0, 1.0]).step_id == 1


def test_a_late_action_is_rejected_and_answered_with_a_fresh_observation(make_driver):
    _, fake, _, actor, _ = make_driver(action_timeout_s=1.0)
    reset = actor.reset(seed=0).observation
    actor.ros.spin_for(1.5)
    obs = actor.send([0.01, 0.0, 0.0, 1.0])
    assert obs.step_id == 0 and "rejected: late action" in obs.status
    assert (obs.header.stamp.sec, obs.header.stamp.nanosec) > (reset.header.stamp.sec, reset.header.stamp.nanosec)
    assert actor.send([0.01, 0.0, 0.0, 1.0]).step_id == 1           # the prompt resend is accepted


def _last_status(actor, statuses, level):
    actor.ros.spin_until(lambda: statuses and statuses[-1].level == level, what=f"driver_status level {level}")
    return statuses[-1]


def test_a_reflex_stops_the_motion_is_reported_and_reset_is_still_served(make_driver):
    node, fake, _, actor, statuses = make_driver()
    actor.reset(seed=0)
    fake.inject_reflex(after_ticks=30)
    obs = actor.send([0.02, 0.0, 0.0, 1.0])
    assert obs.done and obs.step_id == 1 and obs.status.startswith("fault: reflex") and "cartesian_reflex" in obs.status
    assert "stop" in fake.calls
    status = _last_status(actor, statuses, DiagnosticStatus.ERROR)
    assert "reflex" in status.message and status.values[0].value == "reflex"
    n = len(fake.commands)
    assert actor.send([0.0, 0.0, 0.0, 1.0], step_id=1).status.startswith("rejected: no episode running")
    assert _commands_after(fake, n) == []
    response = actor.ros.call(actor.reset_client, type(actor.reset_client.srv_type.Request())(task="", seed=0))
    assert not response.ok and "automatic_error_recovery:=true" in response.message   # no recovery unless asked
    assert "automatic_error_recovery" not in fake.calls


def test_configured_recovery_lets_reset_bring_the_arm_back_after_a_reflex(make_driver):
    node, fake, _, actor, statuses = make_driver(automatic_error_recovery=True)
    actor.reset(seed=0)
    fake.inject_reflex(after_ticks=30)
    assert actor.send([0.02, 0.0, 0.0, 1.0]).status.startswith("fault: reflex")
    response = actor.reset(seed=0)
    assert response.ok and "recovered from reflex" in response.message and "automatic_error_recovery" in fake.calls
    assert _last_status(actor, statuses, DiagnosticStatus.OK).message.startswith(f"episode {response.observation.episode_id}")
    assert actor.send([0.01, 0.0, 0.0, 1.0]).step_id == 1


def test_a_lost_connection_stops_the_motion_is_reported_and_reset_reconnects(make_driver):
    node, fake, _, actor, statuses = make_driver(automatic_error_recovery=True)   # the arm is left in reflex
    actor.reset(seed=0)
    fake.inject_disconnect(after_ticks=10)
    obs = actor.send([0.02, 0.0, 0.0, 1.0])
    assert obs.done and obs.status.startswith("fault: network") and "observation unavailable" in obs.status
    assert _last_status(actor, statuses, DiagnosticStatus.ERROR).values[0].value == "network"
    fake.refuse_connections = True
    from robohorizon_msgs.srv import Reset
    refused = actor.ros.call(actor.reset_client, Reset.Request(task="", seed=0))
    assert not refused.ok and "network" in refused.message
    fake.refuse_connections = False
    response = actor.reset(seed=0)
    assert response.ok and "reconnected, recovered" in response.message
    assert actor.send([0.01, 0.0, 0.0, 1.0]).step_id == 1


def test_the_node_refuses_to_start_without_a_robot_address(ros):
    from robohorizon_nodes.nodes.franka_driver_node import FrankaDriverNode

    with pytest.raises(ValueError, match="needs -p franka.robot_ip"):
        FrankaDriverNode(context=ros.context)


def test_the_node_refuses_a_robot_address_that_does_not_answer(ros):
    """The real path (no fake): a TCP probe of the FCI port fails fast with the reason. Loopback only."""
    from robohorizon_nodes.nodes.franka_driver_node import FrankaDriverNode

    t0 = time.monotonic()
    with pytest.raises(ConnectionError, match="robot 127.0.0.1 does not answer on the FCI port 1000"):
        FrankaDriverNode(context=ros.context, parameter_overrides=_params(**{"franka.robot_ip": "127.0.0.1"}))
    assert time.monotonic() - t0 < 5.0
