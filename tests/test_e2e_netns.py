"""Past one machine, really run: the replay, the learner and one actor pair in network namespace A; a second actor
pair in namespace B, a veth pair between them (addresses only inside the two namespaces, made and removed by this
test). B's nodes find A's over DDS with the README's opt-in (``ROBOHORIZON_NETWORK_DISCOVERY=1``, subnet discovery
plus static peers, UDP only so that the bytes really cross the veth), through ``start_graph.sh`` on each side as a
user runs it on two hosts. Checked: B's episodes reach A's replay, B's actor runs on weights A's learner published;
measured over one window: env steps/s of the local and the remote actor, bytes on the wire per remote env step.

Select with ``-m e2e`` or by file. Needs root and a kernel that allows network namespaces; where the kernel refuses,
the test skips with its words. Every process is stopped even when the test fails (stop_graph.sh in each namespace,
then SIGKILL to any process still carrying a run's marker), then the namespaces are deleted.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import time

import pytest

from robohorizon_nodes.graph import launcher
from tests.graph_fixtures import labelled_demo_store
from tests.netns import NetnsPair, NetnsUnavailable
from tests.ros_harness import ROOT, _shm_files, remove_stale_shm, unique_domain_id
from tests.waiting import wait_until

pytestmark = pytest.mark.e2e
EPISODE_LINE = re.compile(r"episode (\d+): (\d+) steps, .*policy version (\d+)")
COMMON = ["--task", "phone_on_base", "--preset", "tiny", "--mae", "random:0", "--param", "sim:max_steps:=40",
          "--param", "learner:log_every_s:=2.0", "--param", "actor:weights_poll_s:=2.0"]


@pytest.fixture
def pair():
    try:
        made = NetnsPair.create()
    except NetnsUnavailable as exc:
        pytest.skip(f"the kernel refuses network namespaces here: {exc}")
    try:
        yield made
    finally:
        made.close()


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    return labelled_demo_store(tmp_path_factory)


class Side:
    """One "host": a supervised graph run inside one namespace."""

    def __init__(self, pair, side, run_dir, domain_id):
        self.pair, self.side, self.run_dir = pair, side, run_dir
        other = "b" if side == "a" else "a"
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROBOHORIZON_NETWORK_DISCOVERY="1",
                        ROS_AUTOMATIC_DISCOVERY_RANGE="SUBNET", ROS_STATIC_PEERS=pair.address(other),
                        FASTDDS_BUILTIN_TRANSPORTS="UDPv4")

    def script(self, name, *args, timeout_s=240):
        argv = self.pair.command(self.side, ["bash", str(ROOT / "launch_scripts" / name), *args])
        return subprocess.run(argv, env=self.env, cwd=ROOT, capture_output=True, text=True, timeout=timeout_s)

    def log(self, program):
        path = self.run_dir / "logs" / f"{program}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def close(self):
        if (self.run_dir / "supervisord.conf").is_file():
            self.script("stop_graph.sh", "--run", str(self.run_dir), timeout_s=90)
        for pid in launcher.marked_processes(self.run_dir):
            os.kill(pid, signal.SIGKILL)


def online_entries(replay_root):
    path = replay_root / "manifest.json"
    if not path.is_file():
        return []
    return [e for e in json.loads(path.read_text())["entries"] if e["pool"] == "online"]


def test_actors_in_a_second_namespace_feed_the_replay_and_run_the_learners_weights(pair, demos, tmp_path):
    domain = unique_domain_id()
    a = Side(pair, "a", tmp_path / "host_a", domain)
    b = Side(pair, "b", tmp_path / "host_b", domain)
    shm_before = _shm_files()

    def steps():
        entries = online_entries(a.run_dir / "replay")
        return {actor: sum(e["length"] for e in entries if json.loads(e["key"])[0] == actor)
                for actor in ("actor0", "actor1")}

    try:
        started_a = a.script("start_graph.sh", *COMMON, "--actors", "1", "--run", str(a.run_dir),
                             "--only", "replay,learner,sim,reward,actor", "--demos", str(demos))
        assert started_a.returncode == 0, started_a.stdout + started_a.stderr
        started_b = b.script("start_graph.sh", *COMMON, "--actors", "1", "--pair-offset", "1",
                             "--run", str(b.run_dir), "--only", "sim,reward,actor")
        assert started_b.returncode == 0, started_b.stdout + started_b.stderr
        for side in (a, b):     # the opt-in and the peer reached the nodes (launcher.node_environment)
            conf = (side.run_dir / "supervisord.conf").read_text()
            peer = pair.address("b" if side is a else "a")
            assert f'ROS_STATIC_PEERS="{peer}"' in conf and 'ROBOHORIZON_NETWORK_DISCOVERY="1"' in conf, conf
            assert 'FASTDDS_BUILTIN_TRANSPORTS="UDPv4"' in conf

        # B's actor ships its episodes to A's replay, and runs on weights A's learner published
        wait_until(lambda: steps()["actor1"] > 0, 600, "an episode of the actor in namespace B in A's replay")
        wait_until(lambda: any(int(v) >= 1 for *_, v in EPISODE_LINE.findall(b.log("actor_1"))), 600,
                 "an episode of B's actor on a published policy version")
        versions_b = [int(v) for *_, v in EPISODE_LINE.findall(b.log("actor_1"))]
        published = [json.loads(line)["version"] for line in
                     (a.run_dir / "learner" / "policy_versions.jsonl").read_text().splitlines()]
        assert max(versions_b) in published, (versions_b, published)

        # side by side over one window: env steps each actor added to the replay, bytes that crossed the veth
        before, wire_before, t_before = steps(), pair.wire_bytes("a"), time.monotonic()
        wait_until(lambda: steps()["actor1"] >= before["actor1"] + 80, 600, "80 more env steps of B's actor")
        after, wire, elapsed = steps(), pair.wire_bytes("a") - wire_before, time.monotonic() - t_before
        gained = {k: after[k] - before[k] for k in after}
        assert gained["actor0"] > 0, (before, after)
        logged_b = {int(ep) for ep, _, _ in EPISODE_LINE.findall(b.log("actor_1"))}
        shipped_b = {int(json.loads(e["key"])[1]) for e in online_entries(a.run_dir / "replay")
                     if json.loads(e["key"])[0] == "actor1"}
        assert shipped_b <= logged_b, ("an actor1 episode its actor never logged", shipped_b, logged_b)
        print(f"netns run, {elapsed:.0f} s window: env steps into the replay, local actor0 {gained['actor0']} "
              f"({gained['actor0'] / elapsed:.2f}/s), remote actor1 {gained['actor1']} "
              f"({gained['actor1'] / elapsed:.2f}/s); {wire / 1e6:.1f} MB on the veth, "
              f"{wire / gained['actor1'] / 1e3:.0f} kB per remote env step (rewards, chunks, weights, discovery)")
    finally:
        b.close()
        a.close()
        remove_stale_shm(shm_before)
    assert launcher.marked_processes(a.run_dir) == [] and launcher.marked_processes(b.run_dir) == []
