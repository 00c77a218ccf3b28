"""sim_node in-process: reset, lock-step actions with matching step ids, bad actions rejected (also before the
first reset and after an episode ended), node keeps serving."""

import numpy as np
import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter

from robohorizon_msgs.msg import MultiViewObservation
from robohorizon_msgs.srv import Reset
from robohorizon_nodes import graph_names
from robohorizon_nodes.nodes.sim_node import SimNode
from robohorizon_nodes.ros import convert, qos


class Actor:
    """A minimal test actor: collects observations and sends actions for the latest one."""

    def __init__(self, ros):
        self.ros = ros
        self.node = ros.add(Node("test_actor", namespace=graph_names.DEFAULT_NAMESPACE, context=ros.context))
        self.observations: list[MultiViewObservation] = []
        self.node.create_subscription(MultiViewObservation, graph_names.OBSERVATION_TOPIC, self.observations.append,
                                      qos.LOCKSTEP)
        self.pub = self.node.create_publisher(convert.Action, graph_names.ACTION_TOPIC, qos.LOCKSTEP)
        self.reset_client = self.node.create_client(Reset, "reset")

    def reset(self, task="phone_on_base", seed=0):
        n = len(self.observations)
        response = self.ros.call(self.reset_client, Reset.Request(task=task, seed=seed), timeout_s=30)
        self.ros.spin_until(lambda: len(self.observations) > n, what="the reset observation")
        return response

    def send(self, action, episode_id=None, step_id=None, yaw=0.0):
        last = self.observations[-1]
        n = len(self.observations)
        msg = convert.action_to_msg(np.asarray(action, float), yaw_delta_rad=yaw,
                                    episode_id=last.episode_id if episode_id is None else episode_id,
                                    step_id=last.step_id if step_id is None else step_id)
        self.pub.publish(msg)
        self.ros.spin_until(lambda: len(self.observations) > n, timeout_s=10, what="an observation")
        return self.observations[-1]


# End-effector commands (dx_m, dy_m, dz_m, gripper) and how closely the gripper follows their running sum: the arm
# lags a moving command by at most 7.1 mm and is within 2.7 mm one still step later (measured with the cpu preset
# on phone_on_base, put_rubbish_in_bin and stack_wine, seeds 0-3: the same figures for every one).
COMMANDS = ((0.01, 0.0, 0.0, 1.0), (0.01, -0.01, 0.0, 1.0), (0.01, -0.01, 0.01, 1.0), (0.0, 0.0, 0.01, 1.0),
            (0.0, 0.0, 0.0, 1.0))
MOVING_TOLERANCE_M, SETTLED_TOLERANCE_M = 0.010, 0.005


def gripper_xyz(msg: MultiViewObservation) -> np.ndarray:
    state = convert.msg_to_observation(msg)["state"]
    return np.array([state[f"gripper.{axis}"] for axis in "xyz"])


def assert_gripper_follows(reset_obs: MultiViewObservation, step_obs: list, commands=COMMANDS) -> None:
    """The gripper's displacement since the reset matches the commands' running sum at every step (3 cm in x,
    -2 cm in y, 2 cm in z in all for COMMANDS), within the measured lag; the last command is a still one."""
    commanded = np.cumsum(np.asarray(commands)[:, :3], axis=0)
    moved = np.array([gripper_xyz(m) for m in step_obs]) - gripper_xyz(reset_obs)
    error = np.abs(moved - commanded).max(axis=1)
    assert (error[:-1] <= MOVING_TOLERANCE_M).all(), f"moved {moved.round(4)}, commanded {commanded}"
    assert error[-1] <= SETTLED_TOLERANCE_M, f"moved {moved.round(4)}, commanded {commanded}"


@pytest.fixture
def sim_and_actor(ros):
    return start_sim_and_actor(ros)


def start_sim_and_actor(ros, **parameters):
    sim = ros.add(SimNode(context=ros.context,
                          parameter_overrides=[Parameter(k, value=v) for k, v in parameters.items()]))
    actor = Actor(ros)
    ros.spin_until(lambda: sim.obs_pub.get_subscription_count() > 0 and actor.pub.get_subscription_count() > 0,
                   what="discovery between sim_node and the test actor")
    return sim, actor


def test_reset_then_lockstep_actions_give_matching_step_ids(sim_and_actor):
    sim, actor = sim_and_actor
    response = actor.reset(seed=3)
    assert response.ok, response.message
    assert response.observation.step_id == 0 and actor.observations[-1].step_id == 0
    first = convert.msg_to_observation(actor.observations[-1])
    assert first["images_array"].shape == (4, 64, 64, 3) and first["images_array"].std() > 5
    z0 = first["state"]["gripper.z"]
    for k in range(1, 6):
        obs = actor.send([0.0, 0.0, 0.02, 1.0])
        assert obs.step_id == k and obs.status == ""
    assert convert.msg_to_observation(actor.observations[-1])["state"]["gripper.z"] > z0 + 0.03
    assert sorted(m.step_id for m in actor.observations) == list(range(6))


@pytest.mark.parametrize("kind,kwargs,needle", [
    ("nan", dict(action=[float("nan"), 0, 0, 1]), "non-finite"),
    ("inf", dict(action=[0, float("inf"), 0, 1]), "non-finite"),
    ("too far", dict(action=[0.0, 0.0, 0.05, 1]), "beyond max_delta_m"),
    ("yaw", dict(action=[0.0, 0.0, 0.0, 1], yaw=1.0), "beyond max_yaw_delta_rad"),
    ("stale", dict(action=[0.0, 0.0, 0.01, 1], step_id=0), "stale action"),
    ("future", dict(action=[0.0, 0.0, 0.01, 1], step_id=9), "future action"),
    ("other episode", dict(action=[0.0, 0.0, 0.01, 1], episode_id=77), "episode 77"),
])
def test_bad_action_is_rejected_and_the_episode_is_untouched(sim_and_actor, kind, kwargs, needle):
    sim, actor = sim_and_actor
    actor.reset(seed=1)
    actor.send([0.0, 0.0, 0.01, 1.0])          # step 1
    before = convert.msg_to_observation(actor.observations[-1])
    rejected = actor.send(**kwargs)
    assert rejected.step_id == 1 and needle in rejected.status, rejected.status
    assert convert.msg_to_observation(rejected)["state"] == before["state"]
    ok = actor.send([0.0, 0.0, 0.01, 1.0])     # the node keeps serving
    assert ok.step_id == 2 and ok.status == ""


def test_each_action_moves_the_gripper_by_its_commanded_delta_and_sets_the_gripper(sim_and_actor):
    sim, actor = sim_and_actor
    actor.reset(seed=3)
    reset_obs = actor.observations[-1]
    assert convert.msg_to_observation(reset_obs)["gripper_open"]
    assert_gripper_follows(reset_obs, [actor.send(c) for c in COMMANDS])
    closed = actor.send([0.0, 0.0, 0.0, 0.0])
    assert not convert.msg_to_observation(closed)["gripper_open"]
    assert convert.msg_to_observation(closed)["gripper_opening_m"] < \
        convert.msg_to_observation(actor.observations[-2])["gripper_opening_m"]


def test_reset_with_unknown_task_fails_with_reason_and_node_keeps_serving(sim_and_actor):
    sim, actor = sim_and_actor
    bad = actor.ros.call(actor.reset_client, Reset.Request(task="make_coffee", seed=0), timeout_s=10)
    assert not bad.ok and "unknown task 'make_coffee'" in bad.message
    assert actor.reset(seed=2).ok


def test_an_action_before_the_first_reset_is_refused_and_steps_nothing(sim_and_actor):
    sim, actor = sim_and_actor
    # episode 0, step 0 is what the gate holds before any reset: only "no episode running" can refuse it
    actor.pub.publish(convert.action_to_msg(np.array([0.0, 0.0, 0.01, 1.0]), episode_id=0, step_id=0))
    actor.ros.spin_until(lambda: sim.gate.rejected == 1, timeout_s=10, what="the refusal of the early action")
    assert sim.gate.accepted == 0 and sim.last_msg is None     # no physics step, nothing to answer with
    assert actor.reset(seed=1).ok
    assert [m.step_id for m in actor.observations] == [0]       # the refused action published no observation
    assert actor.send([0.0, 0.0, 0.01, 1.0]).step_id == 1       # the first episode runs from step 0 as usual


def test_an_action_after_the_episode_ended_is_refused_with_its_reason_and_reset_starts_the_next(ros):
    sim, actor = start_sim_and_actor(ros, max_steps=2)
    actor.reset(seed=1)
    assert not actor.send([0.0, 0.0, 0.01, 1.0]).done
    last = actor.send([0.0, 0.0, 0.01, 1.0])
    assert last.done and last.step_id == 2 and last.status == ""
    ended = convert.msg_to_observation(last)
    refused = actor.send([0.0, 0.0, 0.01, 1.0])                  # the step id the last observation carries
    assert refused.step_id == 2 and refused.status.startswith("rejected: no episode running"), refused.status
    assert convert.msg_to_observation(refused)["state"] == ended["state"] and sim.gate.accepted == 2
    assert actor.reset(seed=2).ok and actor.observations[-1].episode_id == last.episode_id + 1
    assert actor.send([0.0, 0.0, 0.01, 1.0]).step_id == 1
