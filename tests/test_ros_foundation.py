"""Foundation: interfaces import, conversion round-trips exactly, nodes talk in-process, the guard refuses."""

import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from rclpy.node import Node
from rclpy.serialization import deserialize_message, serialize_message

from robohorizon_msgs.msg import EpisodeChunk, MultiViewObservation
from robohorizon_msgs.srv import Reset
from robohorizon_nodes.data.episode import VIEW_NAMES, Episode
from robohorizon_nodes.ros import convert
from robohorizon_nodes.ros.discovery_guard import discovery_problem
from robohorizon_nodes.ros.qos import LOCKSTEP

ENCODINGS = {"rgb8": (np.uint8, 3), "rgba8": (np.uint8, 4), "mono8": (np.uint8, 0), "mono16": (np.uint16, 0),
             "32FC1": (np.float32, 0)}


def four_views(res=64, seed=0):
    rng = np.random.default_rng(seed)
    return {v: rng.integers(0, 256, (res, res, 3), dtype=np.uint8) for v in VIEW_NAMES}


def sample_observation(step_id=0, res=64):
    return dict(images=four_views(res, step_id), joint_names=[f"j{i}" for i in range(9)],
                joint_pos=np.linspace(-1, 1, 9), joint_vel=np.zeros(9), gripper_opening_m=0.08,
                gripper_open=True, state={"phone.x": 0.5, "grasped.phone": 0.0}, episode_id=3, step_id=step_id,
                task="phone_on_base", camera_k={v: np.array([[50.0, 0, 32], [0, 50.0, 32], [0, 0, 1]])
                                                 for v in VIEW_NAMES})


@st.composite
def images(draw):
    enc = draw(st.sampled_from(sorted(ENCODINGS)))
    dtype, ch = ENCODINGS[enc]
    h, w = draw(st.integers(1, 40)), draw(st.integers(1, 40))
    shape = (h, w) if ch == 0 else (h, w, ch)
    elems = st.floats(-1e6, 1e6, width=32, allow_nan=False) if dtype == np.float32 else None
    return enc, draw(hnp.arrays(dtype, shape, elements=elems))


@settings(max_examples=60, deadline=None)
@given(images())
def test_image_round_trip_is_exact_for_every_encoding_and_shape(case):
    enc, img = case
    back = convert.msg_to_image(convert.image_to_msg(img, enc))
    assert back.dtype == img.dtype and back.shape == img.shape
    assert np.array_equal(back, img)


@pytest.mark.parametrize("bad,encoding,needle", [
    (np.zeros((8, 8, 3), np.float32), "rgb8", "front: expected uint8 (H, W, 3) for rgb8, got float32"),
    (np.zeros((8, 8), np.uint8), "rgb8", "front: expected uint8 (H, W, 3)"),
    (np.zeros((8, 8, 4), np.uint8), "rgb8", "front: expected uint8 (H, W, 3)"),
    (np.zeros((8, 8, 3), np.uint8), "yuv422", "front: unsupported encoding 'yuv422'"),
])
def test_wrong_image_raises_value_error_naming_the_field(bad, encoding, needle):
    with pytest.raises(ValueError, match=None) as exc:
        convert.image_to_msg(bad, encoding, field="front")
    assert needle in str(exc.value)


def test_truncated_image_data_is_rejected():
    msg = convert.image_to_msg(np.zeros((4, 4, 3), np.uint8))
    msg.data = bytes(47)
    with pytest.raises(ValueError, match="image: 47 data bytes, expected 48"):
        convert.msg_to_image(msg)


def test_observation_round_trip_is_exact():
    obs = sample_observation(step_id=7)
    back = convert.msg_to_observation(convert.observation_to_msg(**obs))
    for v in VIEW_NAMES:
        assert np.array_equal(back["images"][v], obs["images"][v])
    assert back["images_array"].shape == (4, 64, 64, 3)
    assert np.array_equal(back["joint_pos"], obs["joint_pos"])
    assert back["state"] == obs["state"] and back["step_id"] == 7 and back["task"] == "phone_on_base"
    assert np.array_equal(back["camera_k"]["wrist"], obs["camera_k"]["wrist"])


def test_observation_missing_a_view_names_it():
    obs = sample_observation()
    del obs["images"]["wrist"]
    with pytest.raises(ValueError, match=r"images: missing view\(s\) \['wrist'\]"):
        convert.observation_to_msg(**obs)


def test_action_round_trip_and_shape_check():
    a = np.array([0.01, -0.02, 0.005, 1.0])
    assert np.array_equal(convert.msg_to_action(convert.action_to_msg(a, episode_id=1, step_id=4)), a)
    with pytest.raises(ValueError, match=r"action: expected shape \(4,\)"):
        convert.action_to_msg(np.zeros(3), episode_id=1, step_id=0)


_TEXT = st.text(st.characters(blacklist_categories=("Cs", "Cc")), max_size=12)
_JSON = st.recursive(st.none() | st.booleans() | st.integers(-2**53, 2**53) | st.floats(allow_nan=False) | _TEXT,
                     lambda inner: st.lists(inner, max_size=3) | st.dictionaries(_TEXT, inner, max_size=3),
                     max_leaves=8)


@st.composite
def episodes(draw):
    t, v, r = draw(st.integers(1, 4)), draw(st.integers(1, 4)), draw(st.integers(1, 5))
    j, a = draw(st.integers(1, 9)), draw(st.integers(1, 5))
    state_names = tuple(draw(st.lists(_TEXT, max_size=4, unique=True)))
    f32 = st.floats(width=32, allow_nan=True, allow_infinity=True)  # NaN/inf too: the round trip is bitwise

    def arr(dtype, shape, elements=None):
        return draw(hnp.arrays(dtype, shape, elements=elements))

    return Episode(
        task=draw(_TEXT), seed=draw(st.integers(-2**62, 2**62)), images=arr(np.uint8, (t, v, r, r, 3)),
        joint_pos=arr(np.float32, (t, j), f32), joint_vel=arr(np.float32, (t, j), f32),
        gripper_open=arr(np.float32, (t,), f32), gripper_opening_m=arr(np.float32, (t,), f32),
        action=arr(np.float32, (t, a), f32), state=arr(np.float32, (t, len(state_names)), f32),
        reward=arr(np.float32, (t,), f32), stage=arr(np.int16, (t,)), success=arr(np.bool_, (t,)),
        state_names=state_names, view_names=tuple(draw(st.lists(_TEXT, min_size=v, max_size=v))),
        description=draw(_TEXT), meta=draw(st.dictionaries(_TEXT, _JSON, max_size=4)))


def assert_same_episode(back: Episode, ep: Episode) -> None:
    """Every field equal; arrays bit for bit (dtype, shape and bytes, so NaN payloads and -0.0 count)."""
    for name, arr in ep.arrays().items():
        got = back.arrays()[name]
        assert got.dtype == arr.dtype and got.shape == arr.shape and got.tobytes() == arr.tobytes(), name
    for name in ("task", "seed", "state_names", "view_names", "description", "meta"):
        assert getattr(back, name) == getattr(ep, name), name
        assert type(getattr(back, name)) is type(getattr(ep, name)), name


@settings(max_examples=60, deadline=None)
@given(episodes())
def test_episode_chunk_round_trip_keeps_every_episode_field_bit_identical(ep):
    msg = convert.episode_to_chunk(ep, actor_id="actor3", episode_id=17, chunk_index=2, last_chunk=False, demo=True)
    wire = deserialize_message(serialize_message(msg), EpisodeChunk)  # what the replay node receives
    assert (wire.actor_id, wire.episode_id, wire.chunk_index, wire.last_chunk, wire.demo) == ("actor3", 17, 2, False, True)
    assert (wire.seed, wire.description) == (ep.seed, ep.description) and wire.header.frame_id == ""
    assert_same_episode(convert.chunk_to_episode(wire), ep)


def test_episode_chunk_with_wrong_sizes_names_the_field():
    ep = Episode(task="t", seed=1, images=np.zeros((2, 1, 2, 2, 3), np.uint8), joint_pos=np.zeros((2, 3), np.float32),
                 joint_vel=np.zeros((2, 3), np.float32), gripper_open=np.ones(2, np.float32),
                 gripper_opening_m=np.zeros(2, np.float32), action=np.zeros((2, 4), np.float32),
                 state=np.zeros((2, 1), np.float32), reward=np.zeros(2, np.float32), stage=np.zeros(2, np.int16),
                 success=np.zeros(2, np.bool_), state_names=("x",), view_names=("front",))
    msg = convert.episode_to_chunk(ep, actor_id="a", episode_id=0)
    msg.num_steps = 3
    with pytest.raises(ValueError, match="images: 24 bytes, expected 3x1x2x2x3"):
        convert.chunk_to_episode(msg)
    msg = convert.episode_to_chunk(ep, actor_id="a", episode_id=0)
    msg.joint_dim = 4
    with pytest.raises(ValueError, match="joint_pos: 6 values, expected 8"):
        convert.chunk_to_episode(msg)


def test_two_nodes_exchange_a_four_view_observation_and_a_service_call(ros):
    driver, client_node = ros.add(Node("driver", context=ros.context)), ros.add(Node("client", context=ros.context))
    pub = driver.create_publisher(MultiViewObservation, "observation", LOCKSTEP)
    resets = []

    def handle_reset(request, response):
        resets.append((request.task, request.seed))
        response.ok = True
        response.observation = convert.observation_to_msg(**sample_observation(0))
        pub.publish(response.observation)
        return response

    driver.create_service(Reset, "reset", handle_reset)
    received = []
    client_node.create_subscription(MultiViewObservation, "observation", received.append, LOCKSTEP)
    client = client_node.create_client(Reset, "reset")
    response = ros.call(client, Reset.Request(task="phone_on_base", seed=5))
    assert response.ok and resets == [("phone_on_base", 5)]
    ros.spin_until(lambda: len(received) == 1, what="the reset observation")
    for step in range(1, 6):
        pub.publish(convert.observation_to_msg(**sample_observation(step)))
    ros.spin_until(lambda: len(received) == 6, what="five more observations")
    assert [m.step_id for m in received] == [0, 1, 2, 3, 4, 5]
    back = convert.msg_to_observation(received[3])
    assert np.array_equal(back["images"]["left_shoulder"], sample_observation(3)["images"]["left_shoulder"])


@pytest.mark.parametrize("env,refused", [
    ({}, True),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET"}, True),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}, False),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "192.168.1.4"}, True),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_STATIC_PEERS": "127.0.0.1;localhost"}, False),
    ({"ROS_AUTOMATIC_DISCOVERY_RANGE": "SUBNET", "ROBOHORIZON_NETWORK_DISCOVERY": "1"}, False),
])
def test_discovery_guard_decisions(env, refused):
    assert (discovery_problem(env) is not None) == refused


def test_a_node_process_refuses_to_start_without_localhost_discovery():
    env = {k: v for k, v in os.environ.items() if k not in ("ROS_AUTOMATIC_DISCOVERY_RANGE",
                                                             "ROBOHORIZON_NETWORK_DISCOVERY")}
    code = ("from robohorizon_nodes.ros.node_main import run_node\n"
            "from rclpy.node import Node\n"
            "import sys; sys.exit(run_node(lambda: Node('x')))\n")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    assert lines == ["refusing to start ROS 2: ROS_AUTOMATIC_DISCOVERY_RANGE is unset, not LOCALHOST "
                     "(source launch_scripts/env.sh, or set ROBOHORIZON_NETWORK_DISCOVERY=1 for a deliberate "
                     "multi-machine graph)"]
