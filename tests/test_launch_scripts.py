"""Every ``launch_scripts/*_node.sh`` starts as a real process with minimal parameters, shows its topics and
services in the ROS graph, and stops cleanly on SIGINT (exit code 0). A script that dies on start fails with
its output; a new node script without an entry in ``EXPECTED`` fails too, so none goes unstarted.

(The in-process tests import every section's module before a node runs; only a fresh process shows a node that
works by accident of import order -- e.g. playback_node dying with "no config section named 'sim'".)
"""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from rclpy.node import Node

from tests.ros_harness import ROOT, RosHarness

pytestmark = pytest.mark.e2e

NODE_SCRIPTS = sorted(p.name for p in (ROOT / "launch_scripts").glob("*_node.sh"))

# script -> (ROS arguments given {tmp} and {recording}, topics and services that must appear)
EXPECTED: dict[str, tuple[list[str], set[str], set[str]]] = {
    "sim_node.sh": (["-p", "resolution:=16"],
                    {"/robohorizon/observation", "/robohorizon/action"}, {"/robohorizon/reset"}),
    "playback_node.sh": (["-p", "recording:={recording}"],
                         {"/robohorizon/observation", "/robohorizon/action"}, {"/robohorizon/reset"}),
    "reward_node.sh": (["-p", "run_dir:={tmp}/reward"],
                       {"/robohorizon/observation", "/robohorizon/reward"}, {"/robohorizon/reward_node/generate"}),
    "keyframe_node.sh": ([], set(), {"/robohorizon/keyframe_node/segment"}),
    "replay_node.sh": (["-p", "root:={tmp}/replay", "-p", "mae_run:=random:0"], set(),
                       {"/robohorizon/replay_node/insert", "/robohorizon/replay_node/sample",
                        "/robohorizon/replay_node/stats"}),
    # the recorder subscribes only to topics that exist; its own parameter services show it is up
    "recorder_node.sh": (["-p", "output:={tmp}/rec.mcap"], set(), {"/robohorizon/recorder_node/list_parameters"}),
    # no driver: the actor waits for one, its lock-step and weights topics already up
    "actor_node.sh": (["-p", "mae_run:=random:0", "-p", "run_dir:={tmp}/actors", "-p", "preset:=tiny"],
                      {"/robohorizon/observation", "/robohorizon/action", "/robohorizon/reward", "/robohorizon/policy"},
                      {"/robohorizon/actor_node/list_parameters"}),
    # no replay: the learner waits for batches, its weights topic and fallback service already up
    "learner_node.sh": (["-p", "run_dir:={tmp}/learner", "-p", "preset:=tiny"], {"/robohorizon/policy"},
                        {"/robohorizon/learner_node/get_weights"}),
}

# script -> (ROS arguments, what its output must say): nodes that cannot run here and must refuse clearly instead.
# franka_driver_node needs a robot: with a loopback address nothing answers on, it must exit non-zero, naming why.
REFUSES: dict[str, tuple[list[str], str]] = {
    "franka_driver_node.sh": (["-p", "franka.robot_ip:=127.0.0.1", "-p", "franka.connect_timeout_s:=1.0"],
                              "robot 127.0.0.1 does not answer on the FCI port 1000"),
}

START_TIMEOUT_S = 90.0  # pybullet + torch imports on a loaded 2-core machine


def test_every_node_script_has_an_entry():
    assert NODE_SCRIPTS, "no launch_scripts/*_node.sh found"
    assert set(NODE_SCRIPTS) == set(EXPECTED) | set(REFUSES), \
        "add the new script's minimal arguments and graph names to EXPECTED (or its refusal to REFUSES)"
    assert not set(EXPECTED) & set(REFUSES)


@pytest.fixture(scope="module")
def recording(tmp_path_factory) -> Path:
    """A 4-step phone_on_base episode at 16 px as MCAP, written as `robohorizon demos` writes it."""
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.data.mcap_io import write_episodes_mcap
    from robohorizon_nodes.sim.env import rollout_expert
    from robohorizon_nodes.sim.robot import JOINT_NAMES
    from robohorizon_nodes.sim.scene import Scene

    path = tmp_path_factory.mktemp("launch") / "tiny.mcap"
    with Scene(load_section("sim", preset="cpu", overrides={"resolution": 16, "max_steps": 4})) as scene:
        episode = rollout_expert(scene, "phone_on_base", 0)
        write_episodes_mcap(path, [episode], scene.camera_k, joint_names=list(JOINT_NAMES))
    return path


def wait_for_graph(peer: Node, harness: RosHarness, proc, topics: set[str], services: set[str]) -> None:
    deadline = time.monotonic() + START_TIMEOUT_S
    missing = (topics, services)
    while time.monotonic() < deadline:
        if not proc.alive():
            pytest.fail(f"{proc.proc.args[1]} died on start (exit {proc.proc.returncode}):\n{proc.log_text()}")
        seen_topics = {name for name, _ in peer.get_topic_names_and_types()}
        seen_services = {name for name, _ in peer.get_service_names_and_types()}
        missing = (topics - seen_topics, services - seen_services)
        if not any(missing):
            return
        harness.spin_for(0.2)
    pytest.fail(f"after {START_TIMEOUT_S:.0f} s still missing topics {sorted(missing[0])} and services "
                f"{sorted(missing[1])}; output:\n{proc.log_text()}")


@pytest.mark.parametrize("script", sorted(REFUSES))
def test_node_script_that_cannot_run_here_refuses_with_its_reason(script, node_processes):
    args, reason = REFUSES[script]
    proc = node_processes(script, "--ros-args", *args)
    deadline = time.monotonic() + START_TIMEOUT_S
    while proc.alive() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not proc.alive(), f"{script} kept running instead of refusing:\n{proc.log_text()}"
    assert proc.proc.returncode != 0 and reason in proc.log_text(), proc.log_text()


@pytest.mark.parametrize("script", sorted(EXPECTED))
def test_node_script_starts_appears_in_the_graph_and_stops_cleanly(script, node_processes, tmp_path, recording):
    args, topics, services = EXPECTED[script]
    ros_args = [a.format(tmp=tmp_path, recording=recording) for a in args]
    proc = node_processes(script, "--ros-args", *ros_args)
    harness = RosHarness(domain_id=node_processes.domain_id)
    try:
        peer = harness.add(Node("launch_script_probe", context=harness.context))
        wait_for_graph(peer, harness, proc, topics, services)
    finally:
        harness.close()
    code = proc.stop()  # SIGINT, then SIGTERM, then SIGKILL (always again in the fixture's finally)
    assert code == 0, f"{script} did not stop cleanly on SIGINT (exit {code}):\n{proc.log_text()}"
    if script == "recorder_node.sh":
        assert (tmp_path / "rec.mcap").is_file(), proc.log_text()  # SIGINT finalised the file
