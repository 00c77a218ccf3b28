"""`robohorizon train` in its default mode: it starts the supervised graph, prints progress read from the nodes'
log lines (graph/progress.py), and stops every process of the graph on SIGINT, leaving a run --resume continues.

The end-to-end test runs the real CLI in a subprocess (tiny preset, the test-only random:0 MAE, 3 generated demos)
on its own ROS domain and always cleans up: stop_graph's logic, then SIGKILL to anything left with the run's
marker, then stale Fast DDS shared-memory files.
"""

from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from robohorizon_nodes.graph import launcher
from robohorizon_nodes.graph.progress import GraphProgress, format_progress
from tests.ros_harness import ROOT, _shm_files, remove_stale_shm, unique_domain_id

ACTOR_LINE = ("[INFO] [1797289323.61] [robohorizon.pair0.actor_node]: episode {id}: {steps} steps, return {ret}, "
              "success {ok}, policy version {v}, spool 3\n")
LEARNER_LINE = ("[INFO] [1797289323.61] [robohorizon.learner_node]: updates {u} (+4 in 10 s), env steps {e}, "
                "version {v}, waiting for data {w}% of the time\n")


def test_progress_reads_actor_and_learner_lines_across_rotation_and_partial_lines(tmp_path):
    logs = tmp_path / "logs"
    logs.mkdir()
    actor = logs / "actor_0.log"
    actor.write_text(ACTOR_LINE.format(id=0, steps=8, ret=1.5, ok=False, v=0) + "unrelated line\n"
                     + ACTOR_LINE.format(id=1, steps=7, ret=2.5, ok=True, v=3)[:40])   # half a line so far
    (logs / "learner.log").write_text(LEARNER_LINE.format(u=12, e=96, v=4, w=7))
    progress = GraphProgress(tmp_path)
    snap = progress.poll()
    assert (snap.env_steps, snap.episodes, snap.actors["0"].policy_version) == (8, 1, 0)
    assert (snap.learner.updates, snap.learner.env_steps, snap.learner.version) == (12, 96, 4)
    assert snap.learner.wait_fraction == pytest.approx(0.07)
    with open(actor, "a") as f:
        f.write(ACTOR_LINE.format(id=1, steps=7, ret=2.5, ok=True, v=3)[40:])
    snap = progress.poll()
    assert (snap.env_steps, snap.episodes, snap.actors["0"].policy_version) == (15, 2, 3)
    actor.rename(logs / "actor_0.log.1")                                   # supervisord rotates the log
    actor.write_text(ACTOR_LINE.format(id=2, steps=5, ret=-1.0, ok=False, v=5))
    (logs / "actor_1.log").write_text(ACTOR_LINE.format(id=0, steps=4, ret=0.0, ok=True, v=5))
    snap = progress.poll()
    assert (snap.env_steps, snap.episodes) == (24, 4)
    line = format_progress(snap, 100, 2.0, 0.5)
    assert "env 24/100" in line and "actor0 v5 actor1 v5" in line and "learner waiting 7%" in line
    assert "return(last 4) 0.75 success 0.50" in line


class TrainProcess:
    """The CLI as a subprocess; its stdout lines collected by a thread (so a wait never blocks on a pipe)."""

    def __init__(self, args, env):
        self.proc = subprocess.Popen([sys.executable, "-m", "robohorizon_nodes.cli.main", "train", *args],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env, cwd=ROOT)
        self.lines: list[str] = []
        self.reader = threading.Thread(target=lambda: self.lines.extend(self.proc.stdout), daemon=True)
        self.reader.start()

    def wait_for(self, predicate, timeout_s):
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and self.proc.poll() is None:
            for line in list(self.lines):
                if predicate(line):
                    return line
            time.sleep(0.2)
        raise AssertionError(f"no matching line within {timeout_s} s (exit {self.proc.poll()}):\n"
                             + "".join(self.lines[-40:]))

    def interrupt(self, timeout_s=120) -> int:
        self.proc.send_signal(signal.SIGINT)
        code = self.proc.wait(timeout=timeout_s)
        self.reader.join(timeout=10)
        return code

    def output(self) -> str:
        return "".join(self.lines)


def _graph_line_with_an_episode(line: str) -> bool:
    return line.startswith("[graph] env ") and " ep 0 " not in line and "policy actor0 v" in line


# The last __init__ line of each node, as rcutils writes it into the supervised log (nodes/*.py).
READY_LINES = {
    "replay": "[INFO] [{t}] [robohorizon.replay_node]: replay_node ready: root=runs/g/replay mae_run=random:0 {{}}",
    "learner": "[INFO] [{t}] [robohorizon.learner_node]: learner_node ready: run_dir=runs/g/learner batch 4 x 8",
    "recorder": "[INFO] [{t}] [robohorizon.recorder_node]: recording ['/robohorizon/pair0/action'] to runs/g/a.mcap",
    "sim_0": "[INFO] [{t}] [robohorizon.pair0.sim_node]: sim_node ready: task=phone_on_base resolution=64",
    "playback_1": "[INFO] [{t}] [robohorizon.pair1.playback_node]: playing 3 episode(s) of ['phone_on_base'] from x",
    "reward_0": "[INFO] [{t}] [robohorizon.pair0.reward_node]: reward_node ready: backend=offline run_dir=runs/g",
    "actor_0": "[INFO] [{t}] [robohorizon.pair0.actor_node]: actor_node pair0 ready: mode=train mae_run=random:0",
}


def test_a_running_node_is_ready_only_once_it_logged_its_ready_line_since_its_start(tmp_path):
    from robohorizon_nodes.graph.readiness import NodeReadiness, format_readiness

    logs = tmp_path / "logs"
    logs.mkdir()
    started = 1797289300.0
    states = {name: {"statename": "RUNNING", "start": int(started)} for name in READY_LINES}
    for name in READY_LINES:     # an earlier process's ready line: before this start, it does not count
        (logs / f"{name}.log").write_text(READY_LINES[name].format(t=started - 60) + "\n"
                                          "[INFO] [1797289301.0] [robohorizon.x]: demo pool: 3 demos added\n")
    nodes = NodeReadiness(logs)
    assert set(nodes.poll(states).values()) == {"starting"}
    for name in ("replay", "recorder", "sim_0", "playback_1", "reward_0", "actor_0"):
        with open(logs / f"{name}.log", "a") as f:
            f.write(READY_LINES[name].format(t=started + 30) + "\n")
    states["actor_0"] = {"statename": "BACKOFF", "start": int(started)}
    readiness = nodes.poll(states)
    assert readiness["learner"] == "starting" and readiness["actor_0"] == "BACKOFF"
    assert format_readiness(readiness) == "5/7 ready; actor_0 BACKOFF, learner starting"
    (logs / "learner.log").rename(logs / "learner.log.1")                     # rotated by supervisord
    (logs / "learner.log").write_text(READY_LINES["learner"].format(t=started + 45) + "\n")
    assert nodes.poll(states)["learner"] == "ready"
    states["learner"] = {"statename": "RUNNING", "start": int(started) + 100}  # restarted since
    assert nodes.poll(states)["learner"] == "starting"


@pytest.mark.e2e
def test_default_mode_starts_the_graph_prints_progress_and_sigint_stops_it(tmp_path):
    out = tmp_path / "run"
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(ROOT), ROS_DOMAIN_ID=str(unique_domain_id()),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    args = ["--task", "phone_on_base", "--preset", "tiny", "--mae", "random:0", "--out", str(out),
            "--steps", "100000", "--set", "log_every_s=1.0"]
    shm_before = _shm_files()
    procs = []
    try:
        first = TrainProcess(args, env)
        procs.append(first)
        line = first.wait_for(_graph_line_with_an_episode, timeout_s=240)
        assert launcher.supervisord_pid(out) is not None and launcher.marked_processes(out)
        assert {"replay", "learner", "recorder", "sim_0", "reward_0", "actor_0"} <= set(launcher.program_states(out))
        assert "upd " in line and "return(last" in line and "learner waiting" in line
        every_node_ready = lambda s: re.match(r"\[graph\] nodes (\d+)/\1 ready\s*$", s) is not None  # noqa: E731
        first.wait_for(every_node_ready, timeout_s=120)                  # each logged its ready line since its start
        assert first.interrupt() == 130, first.output()[-3000:]
        assert "--resume" in first.output() and "stop_graph:" in first.output()
        assert launcher.supervisord_pid(out) is None and launcher.marked_processes(out) == []
        assert (out / "supervisord.conf").is_file() and (out / "run.json").is_file()

        resumed = TrainProcess(args + ["--resume"], env)      # same run dir, the graph starts again
        procs.append(resumed)
        resumed.wait_for(lambda s: s.startswith("[graph] running;"), timeout_s=240)
        so_far = int(next(s for s in resumed.lines if s.startswith("[graph] running;")).split(";")[1].split()[0])
        assert so_far >= 8                                # the earlier run's episodes still count (its logs)
        assert resumed.interrupt() == 130, resumed.output()[-3000:]
        assert launcher.marked_processes(out) == []
    finally:
        for p in procs:
            if p.proc.poll() is None:
                p.proc.kill()
        launcher.stop(out)
        for pid in launcher.marked_processes(out):
            os.kill(pid, signal.SIGKILL)
        remove_stale_shm(shm_before)
