"""keyframe_node in-process: ~/segment answers the same keyframes and key-horizons as the core segmenter, for a
stored episode and for inline arrays, and refuses malformed requests with a reason."""

from __future__ import annotations

import numpy as np
import pytest
from rclpy.node import Node

from robohorizon_msgs.srv import SegmentKeyframes
from robohorizon_nodes import graph_names
from robohorizon_nodes.config import load_section
from robohorizon_nodes.data.episode_store import EpisodeStore
from robohorizon_nodes.nodes.keyframe_node import KeyframeNode
from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter

SERVICE = "/robohorizon/keyframe_node/segment"


@pytest.fixture(scope="module")
def demo_store(tmp_path_factory):
    from robohorizon_nodes.sim.env import rollout_expert
    from robohorizon_nodes.sim.scene import Scene

    store = EpisodeStore(tmp_path_factory.mktemp("demos"))
    with Scene(load_section("sim", preset="cpu", overrides={"resolution": 16})) as scene:
        store.append(rollout_expert(scene, "phone_on_base", seed=0))
    return store


@pytest.fixture
def client(ros):
    ros.add(KeyframeNode(context=ros.context))
    peer = ros.add(Node("test_peer", namespace=graph_names.DEFAULT_NAMESPACE, context=ros.context))
    return peer.create_client(SegmentKeyframes, SERVICE)


def test_segment_a_stored_episode_matches_the_core_segmenter(ros, client, demo_store):
    res = ros.call(client, SegmentKeyframes.Request(store_dir=str(demo_store.root), episode_index=0))
    assert res.ok, res.message
    ep = demo_store.load(0)
    keyframes, horizons = KeyHorizonSegmenter().segment_episode(ep)
    assert list(res.keyframes) == keyframes
    assert list(res.horizon_start) == [h.start for h in horizons]
    assert list(res.horizon_end) == [h.end for h in horizons]
    assert res.keyframes[-1] == len(ep) - 1 and res.horizon_start[0] == 0


def test_segment_inline_arrays(ros, client):
    vel = np.full((30, 7), 0.5, np.float32)
    grip = np.ones(30, np.float32)
    grip[12:] = 0.0
    req = SegmentKeyframes.Request(episode_index=-1, joint_dim=7, joint_vel=vel.ravel().tolist(),
                                   gripper_open=grip.tolist())
    res = ros.call(client, req)
    assert res.ok and list(res.keyframes) == [12, 29]
    assert list(res.horizon_start) == [0, 12] and list(res.horizon_end) == [12, 29]


def test_malformed_requests_are_refused_with_a_reason(ros, client, tmp_path):
    bad = SegmentKeyframes.Request(episode_index=-1, joint_dim=7, joint_vel=[0.0] * 10, gripper_open=[1.0] * 3)
    res = ros.call(client, bad)
    assert not res.ok and "joint_dim" in res.message
    res = ros.call(client, SegmentKeyframes.Request(store_dir=str(tmp_path / "nowhere"), episode_index=0))
    assert not res.ok and "not an episode store" in res.message


@pytest.mark.parametrize("bad_value", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_joint_velocity_is_refused_with_a_reason(ros, client, bad_value):
    vel = np.full((30, 7), 0.5, np.float32)
    vel[17, 3] = bad_value
    req = SegmentKeyframes.Request(episode_index=-1, joint_dim=7, joint_vel=vel.ravel().tolist(),
                                   gripper_open=[1.0] * 30)
    res = ros.call(client, req)
    assert not res.ok
    assert "non-finite" in res.message and "frame 17" in res.message and "joint 3" in res.message
    assert len(res.keyframes) == 0


@pytest.mark.parametrize("bad_value", [0.5, 2.0, -1.0])
def test_gripper_value_other_than_0_or_1_is_refused_with_a_reason(ros, client, bad_value):
    grip = np.ones(30, np.float32)
    grip[12:] = 0.0
    grip[20] = bad_value
    req = SegmentKeyframes.Request(episode_index=-1, joint_dim=7, joint_vel=[0.5] * 210, gripper_open=grip.tolist())
    res = ros.call(client, req)
    assert not res.ok
    assert "gripper_open must be 0 (closed) or 1 (open)" in res.message and "frame 20" in res.message
    assert len(res.keyframes) == 0
