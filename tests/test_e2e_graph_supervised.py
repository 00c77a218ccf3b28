"""End to end through launch_scripts/start_graph.sh and stop_graph.sh: the whole graph under supervisord.

Select with ``-m e2e`` or by file. Every process is stopped even when a test fails (stop_graph.sh, then any process
still carrying the run's marker is killed, then stale Fast DDS shared-memory files removed).
The replay test plays two actors itself against the supervised replay (InsertChunk, the acks kept as the actors
would keep them); the full-graph tests run every node (2 real actor pairs, tiny presets, 40-step episodes) and kill
the learner, then an actor. The 3 demos are generated and labelled once (graph/demo_inputs.py) and passed as --demos.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import signal
import subprocess
import time

import numpy as np
import pytest

from robohorizon_nodes.data.episode import EpisodeBuilder
from robohorizon_nodes.graph import launcher
from tests.graph_fixtures import labelled_demo_store
from tests.ros_harness import ROOT, RosHarness, _shm_files, remove_stale_shm
from tests.waiting import wait_until

pytestmark = pytest.mark.e2e
RES = 64       # the replay's cpu preset resolution (= the random test MAE's)


class Graph:
    """One supervised graph in ``run_dir`` on its own ROS domain; ``close()`` ends all of it."""

    def __init__(self, run_dir, domain_id):
        self.run_dir, self.domain_id = run_dir, domain_id
        self.env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        self.shm_before = _shm_files()

    def script(self, name, *args, timeout_s=180):
        return subprocess.run(["bash", str(ROOT / "launch_scripts" / name), *args], env=self.env, cwd=ROOT,
                              capture_output=True, text=True, timeout=timeout_s)

    def pid(self, program):
        return launcher.program_states(self.run_dir)[program]["pid"]

    def wait_restarted(self, program, old_pid, timeout_s=60):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            info = launcher.program_states(self.run_dir)[program]
            if info["statename"] == "RUNNING" and info["pid"] not in (0, old_pid):
                return info["pid"]
            time.sleep(0.2)
        raise TimeoutError(f"{program} was not restarted within {timeout_s} s: {info}")

    def log(self, program):
        path = self.run_dir / "logs" / f"{program}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def close(self):
        done = self.script("stop_graph.sh", "--run", str(self.run_dir), timeout_s=90)
        for pid in launcher.marked_processes(self.run_dir):      # belt and braces: nothing of ours outlives us
            os.kill(pid, signal.SIGKILL)
        remove_stale_shm(self.shm_before)
        return done


@pytest.fixture
def graph(tmp_path):
    from tests.ros_harness import unique_domain_id

    g = Graph(tmp_path / "run", unique_domain_id())
    try:
        yield g
    finally:
        g.close()


@pytest.fixture(scope="module")
def demos(tmp_path_factory):
    return labelled_demo_store(tmp_path_factory)


def manifest_checksums(replay_root):
    """{episode key: the sha256 of each of its files}, from the manifest; each listed file's bytes re-hashed."""
    manifest = json.loads((replay_root / "manifest.json").read_text())
    out = {}
    for entry in manifest["entries"]:
        files = entry["files"]
        for rec in files.values():
            assert hashlib.sha256((replay_root / "chunks" / rec["name"]).read_bytes()).hexdigest() == rec["sha256"]
        out[entry["key"]] = tuple(files[k]["sha256"] for k in sorted(files))
    return out


def episode(length, tag):
    """An episode of phone_on_base's state names at 64 px whose front image encodes (tag, t)."""
    b = EpisodeBuilder("phone_on_base", tag, ("x",), meta={"tag": tag})
    for t in range(length):
        images = np.full((4, RES, RES, 3), (tag * 40 + t) % 256, np.uint8)
        b.add(images=images, joint_pos=np.zeros(9), joint_vel=np.ones(9), gripper_open=1.0, gripper_opening_m=0.04,
              state=[0.0], action=[0.001 * t, 0.0, 0.0, 1.0], reward=float(t))
    return b.build()


class FakeActors:
    """Two actors' worth of InsertChunk calls, with the acks they got."""

    def __init__(self, ros):
        from robohorizon_msgs.srv import InsertChunk
        from std_srvs.srv import Trigger

        self.ros, self.InsertChunk = ros, InsertChunk
        self.node = ros.add(__import__("rclpy").create_node("test_actors", context=ros.context))
        self.insert = self.node.create_client(InsertChunk, "/robohorizon/replay_node/insert")
        self.stats_client = self.node.create_client(Trigger, "/robohorizon/replay_node/stats")
        self.Trigger = Trigger
        self.acked: dict[tuple[str, int], tuple[int, bool]] = {}    # key -> (steps, duplicate)

    def send(self, actor_id, episode_id, ep, timeout_s=30):
        from robohorizon_nodes.ros.convert import episode_to_chunk

        req = self.InsertChunk.Request(chunk=episode_to_chunk(ep, actor_id=actor_id, episode_id=episode_id))
        res = self.ros.call(self.insert, req, timeout_s=timeout_s)
        assert res.ok, res.message
        self.acked[(actor_id, episode_id)] = (len(ep), res.duplicate)
        return res

    def stats(self, tries=3):
        """The replay's counters; retried, as a request may go to a killed server's stale discovery entry."""
        for attempt in range(tries):
            try:
                return json.loads(self.ros.call(self.stats_client, self.Trigger.Request(), timeout_s=20).message)
            except TimeoutError:
                if attempt == tries - 1:
                    raise


def test_supervised_graph_status_restart_after_kill9_and_no_acked_chunk_lost(graph, demos):
    started = graph.script("start_graph.sh", "--task", "phone_on_base", "--preset", "tiny", "--actors", "2",
                           "--run", str(graph.run_dir), "--only", "replay,sim,reward,recorder", "--demos", str(demos),
                           "--param", "replay:mae_run:=random:0", "--param", "replay:stats_period_s:=0.0")
    assert started.returncode == 0, started.stdout + started.stderr
    for name in ("config.yaml", "versions.json", "supervisord.conf", "supervisord.pid"):
        assert (graph.run_dir / name).is_file(), name
    status = graph.script("start_graph.sh", "--status", "--run", str(graph.run_dir))
    assert status.returncode == 0, status.stdout + status.stderr
    programs = {"replay", "recorder", "sim_0", "reward_0", "sim_1", "reward_1"}
    lines = status.stdout.splitlines()
    readiness = [line for line in lines if line.startswith("nodes: ")]   # ready vs merely RUNNING, one line
    program_lines = [line for line in lines if not line.startswith("nodes: ")]
    assert len(readiness) == 1 and "/6 ready" in readiness[0], status.stdout
    assert {line.split()[0] for line in program_lines} == programs
    assert all(" RUNNING " in line for line in program_lines)
    assert {p.name.removesuffix(".log") for p in (graph.run_dir / "logs").glob("*.log")} >= programs
    conf = (graph.run_dir / "supervisord.conf").read_text()
    assert "inet_http_server" not in conf and f'ROS_DOMAIN_ID="{graph.domain_id}"' in conf

    ros = RosHarness(domain_id=graph.domain_id)
    try:
        actors = FakeActors(ros)
        for i in range(3):                                   # both actors' episodes reach the replay
            for actor in ("actor0", "actor1"):
                actors.send(actor, i, episode(6 + i, tag=10 * int(actor[-1]) + i))
        before = actors.stats()
        demo_steps = before["demo_steps"]                    # the 3 demos start_graph.sh put into the demo pool
        assert demo_steps > 0 and before["episodes"] == 3 + 6
        assert before["steps"] - demo_steps == before["online_steps_inserted"] == 2 * (6 + 7 + 8)
        checksums = manifest_checksums(graph.run_dir / "replay")
        assert len(checksums) == 9 and {f"demo-{s}" for s in range(3)} <= set(checksums)

        old, log_offset = graph.pid("replay"), len(graph.log("replay"))
        os.kill(old, signal.SIGKILL)                         # kill -9 the replay mid-run
        new = graph.wait_restarted("replay", old)
        assert new != old
        wait_for(lambda: "replay_node ready" in graph.log("replay")[log_offset:], 120, "the restarted replay serving")
        after = actors.stats()                               # the restarted replay holds every acked episode
        assert (after["episodes"], after["steps"]) == (before["episodes"], before["steps"])
        assert after["online_steps_inserted"] == before["online_steps_inserted"]
        assert manifest_checksums(graph.run_dir / "replay") == checksums     # same bytes, demos not re-inserted
        # the actors' retries of chunks whose ack they might have lost: duplicates, nothing stored twice
        for i in range(3):
            for actor in ("actor0", "actor1"):
                res = actors.send(actor, i, episode(6 + i, tag=10 * int(actor[-1]) + i))
                assert res.duplicate, (actor, i, res.message)
        actors.send("actor0", 3, episode(5, tag=3))          # and new chunks go on being accepted
        final = actors.stats()
        assert (final["episodes"], final["steps"]) == (10, before["steps"] + 5)
        assert final["duplicates"] == 6
        assert {k: v for k, v in manifest_checksums(graph.run_dir / "replay").items() if k in checksums} == checksums

        old_sim = graph.pid("sim_1")
        os.kill(old_sim, signal.SIGKILL)                     # a driver of pair 1 dies: supervisord restarts it
        graph.wait_restarted("sim_1", old_sim)
        assert "exited: sim_1 (terminated by SIGKILL" in (graph.run_dir / "logs" / "supervisord.log").read_text()
    finally:
        ros.close()
    pids = [info["pid"] for info in launcher.program_states(graph.run_dir).values()]
    stopped = graph.close()
    assert stopped.returncode == 0, stopped.stdout + stopped.stderr
    assert launcher.marked_processes(graph.run_dir) == []
    assert not any(os.path.exists(f"/proc/{p}") and not launcher._is_zombie(p) for p in pids)
    assert launcher.supervisord_pid(graph.run_dir) is None


# ---- the whole graph: 2 actor pairs, learner, replay, recorder --------------------------------------------------
EPISODE_LINE = re.compile(r"episode (\d+): (\d+) steps, .*policy version (\d+)")
READY_LINE = "actor_node actor1 ready:"
LEARNER_LINE = re.compile(r"updates (\d+) \(.*env steps (\d+), version (\d+)")


class PolicyListener:
    """Every PolicyWeights message seen on /robohorizon/policy: (version, sha256 of the blob matches, publish time s)."""

    def __init__(self, ros):
        import rclpy

        from robohorizon_msgs.msg import PolicyWeights
        from robohorizon_nodes.ros import qos

        self.ros, self.seen = ros, []
        node = ros.add(rclpy.create_node("policy_listener", context=ros.context))
        node.create_subscription(PolicyWeights, "/robohorizon/policy", self.on_weights, qos.LATCHED)

    def on_weights(self, msg):
        ok = hashlib.sha256(bytes(msg.blob)).hexdigest() == msg.sha256
        self.seen.append((int(msg.version), ok, msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec))

    def latest(self):
        return max((v for v, _, _ in self.seen), default=0)

    def published_after(self, t_s):
        return [v for v, _, stamp in self.seen if stamp > t_s]


def published_version(run_dir):
    path = run_dir / "learner" / "policy_version.json"
    return json.loads(path.read_text())["value"] if path.exists() else 0


def wait_for(predicate, timeout_s, what, ros=None):
    wait_until(predicate, timeout_s, what, between=ros.spin_for if ros is not None else None)


@pytest.fixture(scope="module")
def full_graph(tmp_path_factory, demos):
    from tests.ros_harness import unique_domain_id

    g = Graph(tmp_path_factory.mktemp("full") / "run", unique_domain_id())
    ros = None
    try:
        started = g.script("start_graph.sh", "--task", "phone_on_base", "--preset", "tiny", "--actors", "2",
                           "--run", str(g.run_dir), "--mae", "random:0", "--demos", str(demos),
                           "--param", "sim:max_steps:=40", "--param", "replay:stats_period_s:=5.0",
                           "--param", "learner:log_every_s:=2.0", "--param", "actor:weights_poll_s:=2.0")
        assert started.returncode == 0, started.stdout + started.stderr
        ros = RosHarness(domain_id=g.domain_id)
        yield g, ros, PolicyListener(ros)
    finally:
        if ros is not None:
            ros.close()
        g.close()


def test_full_graph_learns_and_a_kill9d_learner_resumes_with_increasing_versions(full_graph):
    graph, ros, policy = full_graph
    wait_for(lambda: "demo pool: 3 demos added" in graph.log("replay"), 240, "the demo pool filled")
    learner_lines = lambda: [tuple(map(int, m)) for m in LEARNER_LINE.findall(graph.log("learner"))]  # noqa: E731
    # past the 2 demo-only updates into the ratio phase (1 update / 8 env steps of the actors' episodes)
    wait_for(lambda: any(u > 2 and env > 0 for u, env, _ in learner_lines()), 240, "updates in the ratio phase")
    ckpt_path = graph.run_dir / "learner" / "learner.pt"

    def checkpointed_updates() -> int:                       # written by rename: a complete file or none
        if not ckpt_path.is_file():
            return 0
        return int(__import__("torch").load(ckpt_path, weights_only=False)["updates"])

    # The kill must hit a learner whose checkpoint is past the demo-only updates, else "resumed with more than
    # 2 updates" cannot hold; on a loaded machine that checkpoint comes late, so wait for it, not for a window.
    wait_for(lambda: checkpointed_updates() > 2, 240, "a learner checkpoint past the demo-only updates")
    wait_for(lambda: policy.latest() >= 2, 180, "published weights", ros)
    assert all(ok for _, ok, _ in policy.seen)
    versions = [v for v, _, _ in policy.seen]
    assert versions == sorted(set(versions))               # each message newer than the last
    for updates, env_steps, _ in learner_lines():
        assert updates <= 2 + env_steps // 8 + 1            # the ratio holds (+1: the update being logged)

    checkpoint = __import__("torch").load(ckpt_path, weights_only=False)
    old, log_offset = graph.pid("learner"), len(graph.log("learner"))
    before = max(published_version(graph.run_dir), policy.latest())
    killed_at = time.time()                                 # the stamps are the learner's wall clock (same host)
    os.kill(old, signal.SIGKILL)
    graph.wait_restarted("learner", old, timeout_s=180)
    wait_for(lambda: "resumed" in graph.log("learner")[log_offset:], 180, "the resume line")
    resumed = re.search(r"resumed .*: (\d+) updates, env steps (\d+), last version (\d+)",
                        graph.log("learner")[log_offset:])
    assert resumed, graph.log("learner")[log_offset:]
    updates, _env, last_version = map(int, resumed.groups())
    assert updates >= checkpoint["updates"] + checkpoint.get("skipped_updates", 0) and updates > 2
    assert last_version >= before                           # the durable counter survived the kill
    wait_for(lambda: policy.published_after(killed_at), 240, "weights from the restarted learner", ros)
    resume_version = policy.published_after(killed_at)[0]   # published on resume; then it trains on
    assert resume_version > before, (resume_version, before)
    new_lines = lambda: [tuple(map(int, m)) for m in LEARNER_LINE.findall(graph.log("learner")[log_offset:])]  # noqa
    wait_for(lambda: any(u > updates for u, _, _ in new_lines()), 240, "updates after resuming")
    wait_for(lambda: policy.latest() > resume_version, 240, "a version published by the resumed learner's updates",
             ros)
    after = policy.published_after(killed_at)
    assert after == sorted(set(after)) and after[0] > before and all(ok for _, ok, _ in policy.seen)


def test_full_graph_a_kill9d_actor_restarts_on_the_latest_weights_and_its_episodes_reach_the_replay(full_graph):
    graph, ros, policy = full_graph
    wait_for(lambda: len(EPISODE_LINE.findall(graph.log("actor_1"))) >= 1, 120, "an episode of actor_1")
    old, log_offset = graph.pid("actor_1"), len(graph.log("actor_1"))
    latest = published_version(graph.run_dir)               # what the learner had published at the kill
    assert latest >= 1
    os.kill(old, signal.SIGKILL)
    graph.wait_restarted("actor_1", old, timeout_s=90)
    # Lines the killed process printed just before the kill can reach the log after log_offset was read
    # (supervisord copies its output over), so the new process's episodes are those after its own ready line.
    since_ready = lambda: graph.log("actor_1")[log_offset:].partition(READY_LINE)[2]  # noqa: E731
    # the restarted actor loads the weights and may be held by the replay's rate limiter until the learner samples:
    # as slow as the learner's waits above on a loaded machine
    wait_for(lambda: EPISODE_LINE.search(since_ready()), 240, "an episode after the restart")
    episode_id, steps, version = map(int, EPISODE_LINE.search(since_ready()).groups())
    assert version >= latest and steps >= 1                 # its first episode already ran on the latest weights
    keys = lambda: {tuple(json.loads(e["key"])) for e in json.loads(  # noqa: E731
        (graph.run_dir / "replay" / "manifest.json").read_text())["entries"] if e["pool"] == "online"}
    wait_for(lambda: ("actor1", episode_id) in keys(), 90, f"actor1 episode {episode_id} in the replay")
    assert {a for a, _ in keys()} == {"actor0", "actor1"}   # both actors' episodes reached the replay
