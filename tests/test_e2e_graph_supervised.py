"""End to end through launch_scripts/start_graph.sh and stop_graph.sh: the whole graph under supervisord.

Select with ``-m e2e`` or by file. Every process is stopped even when a test fails (stop_graph.sh, then any process
still carrying the run's marker is killed, then stale Fast DDS shared-memory files removed).
Until actor_node lands, the test itself plays the two actors against the supervised replay (InsertChunk, the acks
kept as the actors would keep them).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time

import numpy as np
import pytest

from robohorizon_nodes.data.episode import EpisodeBuilder
from robohorizon_nodes.graph import launcher
from tests.ros_harness import ROOT, RosHarness, _mapped_shm_files, _shm_files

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
        for name in sorted((_shm_files() - self.shm_before) - _mapped_shm_files()):
            try:
                os.unlink(f"/dev/shm/{name}")
            except OSError:
                pass
        return done


@pytest.fixture
def graph(tmp_path):
    from tests.ros_harness import unique_domain_id

    g = Graph(tmp_path / "run", unique_domain_id())
    try:
        yield g
    finally:
        g.close()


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

    def stats(self):
        return json.loads(self.ros.call(self.stats_client, self.Trigger.Request(), timeout_s=30).message)


def test_supervised_graph_status_restart_after_kill9_and_no_acked_chunk_lost(graph):
    started = graph.script("start_graph.sh", "--task", "phone_on_base", "--preset", "tiny", "--actors", "2",
                           "--run", str(graph.run_dir), "--only", "replay,sim,reward,recorder",
                           "--param", "replay:mae_run:=random:0", "--param", "replay:stats_period_s:=0.0")
    assert started.returncode == 0, started.stdout + started.stderr
    for name in ("config.yaml", "versions.json", "supervisord.conf", "supervisord.pid"):
        assert (graph.run_dir / name).is_file(), name
    status = graph.script("start_graph.sh", "--status", "--run", str(graph.run_dir))
    assert status.returncode == 0, status.stdout + status.stderr
    programs = {"replay", "recorder", "sim_0", "reward_0", "sim_1", "reward_1"}
    assert {line.split()[0] for line in status.stdout.splitlines()} == programs
    assert all(" RUNNING " in line for line in status.stdout.splitlines())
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
        assert before["episodes"] == 6 and before["steps"] == 2 * (6 + 7 + 8)

        old = graph.pid("replay")
        os.kill(old, signal.SIGKILL)                         # kill -9 the replay mid-run
        new = graph.wait_restarted("replay", old)
        assert new != old
        after = actors.stats()                               # the restarted replay holds every acked episode
        assert (after["episodes"], after["steps"]) == (before["episodes"], before["steps"])
        # the actors' retries of chunks whose ack they might have lost: duplicates, nothing stored twice
        for i in range(3):
            for actor in ("actor0", "actor1"):
                res = actors.send(actor, i, episode(6 + i, tag=10 * int(actor[-1]) + i))
                assert res.duplicate, (actor, i, res.message)
        actors.send("actor0", 3, episode(5, tag=3))          # and new chunks go on being accepted
        final = actors.stats()
        assert (final["episodes"], final["steps"]) == (7, before["steps"] + 5)
        assert final["duplicates"] == 6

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
