"""End to end: a sim run recorded to MCAP, replayed through ``start_graph.sh --driver playback`` into the graph;
the actor (its spooled episodes) and the recorder (its MCAP) see the same observations as the recording --
byte-identical images, step by step.

The graph runs recorder + driver + reward + actor (no replay/learner: the actor acts on its initial policy and
its episode chunks stay in its on-disk spool, which is what this test reads).
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest

from tests.test_e2e_graph_supervised import RES, Graph, wait_for

pytestmark = pytest.mark.e2e
STEPS = 6


@pytest.fixture
def sim_recording(tmp_path):
    """Two expert episodes of phone_on_base at the test MAE's resolution, as `robohorizon demos` writes them."""
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.data.mcap_io import write_episodes_mcap
    from robohorizon_nodes.sim.env import rollout_expert
    from robohorizon_nodes.sim.robot import JOINT_NAMES
    from robohorizon_nodes.sim.scene import Scene

    path = tmp_path / "sim_run.mcap"
    with Scene(load_section("sim", preset="cpu", overrides={"resolution": RES, "max_steps": STEPS})) as scene:
        episodes = [rollout_expert(scene, "phone_on_base", seed) for seed in (0, 1)]
        write_episodes_mcap(path, episodes, scene.camera_k, joint_names=list(JOINT_NAMES))
    return path


def spooled_episodes(spool_dir):
    from rclpy.serialization import deserialize_message

    from robohorizon_msgs.msg import EpisodeChunk
    from robohorizon_nodes.graph.chunk_spool import ChunkSpool
    from robohorizon_nodes.ros.convert import chunk_to_episode

    spool = ChunkSpool(spool_dir, max_bytes=1 << 30, max_chunks=10_000)
    return [(msg.view_names, chunk_to_episode(msg)) for msg in
            (deserialize_message(spool.read(key), EpisodeChunk) for key in spool.pending())]


def test_a_recorded_sim_run_replays_through_the_graph_with_byte_identical_images(tmp_path, sim_recording):
    from robohorizon_nodes.data.episode import VIEW_NAMES
    from robohorizon_nodes.data.codec import decode_observation
    from robohorizon_nodes.data.mcap_io import read_messages
    from robohorizon_nodes.driver.playback import RecordedEpisodes
    from tests.ros_harness import unique_domain_id

    graph = Graph(tmp_path / "run", unique_domain_id())
    try:
        started = graph.script(
            "start_graph.sh", "--driver", "playback", "--recording", str(sim_recording), "--task", "phone_on_base",
            "--preset", "tiny", "--actors", "1", "--run", str(graph.run_dir), "--mae", "random:0",
            "--only", "recorder,sim,reward,actor", "--image-every-n", "1",
            "--param", "actor:wait_for_weights:=false", "--param", "actor:reward_wait_s:=0.5",
            "--wait-s", "420", timeout_s=480)          # torch imports take minutes on a loaded 2-core machine
        assert started.returncode == 0, started.stdout + started.stderr
        assert "playback_0" in started.stdout and "sim_0" not in started.stdout
        spool = graph.run_dir / "actors" / "actor0" / "spool"
        wait_for(lambda: spool.is_dir() and len(spooled_episodes(spool)) >= 2, 420, "two spooled actor episodes")
    finally:
        stopped = graph.close()        # SIGINT: the recorder finalises its MCAP
    assert stopped.returncode == 0, stopped.stdout + stopped.stderr

    source = RecordedEpisodes.from_mcap(sim_recording).episodes
    source_images = [np.stack([o["images_array"] for o in steps]) for steps in source]   # (T, V, H, W, 3)
    recorded = defaultdict(dict)                                    # driver episode -> step -> (V, H, W, 3)
    recordings = sorted((graph.run_dir / "recording").glob("*.mcap"))
    for path in recordings:
        for _topic, _t, msg in read_messages(path, ["/robohorizon/pair0/observation"]):
            obs = decode_observation(msg)
            if not obs["status"]:                                   # the accepted steps, not re-sent rejections
                recorded[obs["episode_id"]][obs["step_id"]] = obs["images_array"]
    assert recorded, f"the recorder saw no observations in {[(p.name, p.stat().st_size) for p in recordings]}"

    matched = 0
    for view_names, ep in spooled_episodes(spool):
        views = [VIEW_NAMES.index(v) for v in view_names]
        actor_images = ep.images                                    # (T, V', H, W, 3) as the actor stored them
        which = [i for i, src in enumerate(source_images)
                 if len(src) >= len(actor_images) and np.array_equal(src[:len(actor_images), views], actor_images)]
        assert which, f"actor episode {ep.seed}: its images match no recorded episode byte for byte"
        by_recorder = [steps for steps in recorded.values()
                       if len(steps) >= len(actor_images) and
                       all(np.array_equal(steps[t][views], actor_images[t]) for t in range(len(actor_images)))]
        assert by_recorder, f"actor episode {ep.seed}: the recorder saw other images"
        matched += 1
    assert matched >= 2
