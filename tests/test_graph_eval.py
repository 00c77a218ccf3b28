"""Periodic evaluation in graph mode: the eval pair (sim + reward + actor in ``mode:=eval`` under
/robohorizon/eval) evaluates the newest policy every ``train.eval_every`` learner env steps on the held-out seeds
``train.eval_seed_base + i``, never inserts into the replay, and leaves one record per round in
``RUN/eval/metrics.jsonl`` that ``robohorizon train``'s progress prints (graph/eval_rounds.py, graph/progress.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from robohorizon_nodes import graph_names
from robohorizon_nodes.config import load_section
from robohorizon_nodes.graph.eval_rounds import EvalRounds
from robohorizon_nodes.graph.graph_spec import GraphSettings, graph_programs
from robohorizon_nodes.graph.policy_versions import VERSIONS_FILE, PolicyVersionLog
from robohorizon_nodes.graph.progress import GraphProgress, format_eval, format_progress
from robohorizon_nodes.train.metrics import plot_curve, read_metrics
from tests.graph_fixtures import ENCODER, RESOLUTION, TASK, make_learner, make_pair, make_replay, params
from tests.test_train_graph_cli import ACTOR_LINE

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def one_thread():
    torch.set_num_threads(1)


def summary(seed, ret=1.0, success=False, stage=0):
    return {"seed": seed, "return": ret, "success": success, "steps": 20, "max_stage": stage}


# ---- the schedule, ROS-free ------------------------------------------------------------------------------------
def test_rounds_run_the_newest_version_every_eval_every_env_steps_on_fixed_seeds_and_resume(tmp_path):
    versions = PolicyVersionLog(tmp_path / "learner" / VERSIONS_FILE)
    train_cfg = load_section("train", preset="tiny", overrides={"eval_every": 100, "eval_episodes": 2,
                                                                "eval_seed_base": 50_000})
    rounds = EvalRounds(tmp_path / "eval", versions, train_cfg, num_stages=2)
    swaps = []

    def swap_to(version):
        return lambda: swaps.append(version) or version

    versions.append(1, updates=10, env_steps=60)
    assert rounds.next_seed(1, swap_to(1)) is None and swaps == []     # 60 < eval_every: nothing due
    assert rounds.next_seed(2, swap_to(2)) is None                     # a version the log does not list yet
    versions.append(2, updates=20, env_steps=120)
    assert rounds.next_seed(2, swap_to(2)) == 50_000 and swaps == [2]
    assert rounds.record(summary(50_000, ret=2.0, stage=1)) is None
    versions.append(3, updates=30, env_steps=180)
    assert rounds.next_seed(3, swap_to(3)) == 50_001 and swaps == [2]  # mid-round: no swap, the next seed
    row = rounds.record(summary(50_001, ret=4.0, success=True, stage=2))
    assert row["policy_version"] == 2 and (row["updates"], row["env_steps"]) == (20, 120)
    assert row["success_rate"] == 0.5 and row["return_mean"] == 3.0 and row["max_stage_mean"] == 1.5
    assert (row["stage_reached_1"], row["stage_reached_2"], row["episodes"]) == (1.0, 0.5, 2)
    assert rounds.next_seed(3, swap_to(3)) is None                     # 180 - 120 < 100
    versions.append(4, updates=40, env_steps=220)
    reopened = EvalRounds(tmp_path / "eval", PolicyVersionLog(versions.path), train_cfg, num_stages=2)
    assert reopened.next_seed(4, swap_to(4)) == 50_000 and swaps[-1] == 4
    with pytest.raises(ValueError, match="seed 50001"):
        reopened.record(summary(50_001))
    rows = [r for r in read_metrics(tmp_path / "eval" / "metrics.jsonl") if r["kind"] == "eval"]
    assert [r["policy_version"] for r in rows] == [2]
    plot_curve(tmp_path / "eval" / "metrics.jsonl", tmp_path / "curve.png")   # the one-process loop's plot reads it
    assert (tmp_path / "curve.png").stat().st_size > 0


def test_a_torn_last_version_line_waits_for_its_end(tmp_path):
    log = PolicyVersionLog(tmp_path / VERSIONS_FILE)
    log.append(1, 5, 40)
    with open(log.path, "a") as f:
        f.write('{"version": 2, "upd')
    assert log.lookup(1)["env_steps"] == 40 and log.lookup(2) is None
    with open(log.path, "a") as f:
        f.write('ates": 9, "env_steps": 80}\n')
    assert log.lookup(2)["updates"] == 9


def test_a_line_torn_by_a_kill_loses_only_itself_and_a_version_never_steps_back(tmp_path):
    log = PolicyVersionLog(tmp_path / VERSIONS_FILE)
    log.append(1, 5, 40)
    with open(log.path, "a") as f:
        f.write('{"version": 2, "upd')                   # the learner killed inside its append
    again = PolicyVersionLog(log.path)                    # the restarted learner
    again.append(3, 10, 80)
    reader = PolicyVersionLog(log.path)
    assert reader.lookup(1)["updates"] == 5 and reader.lookup(2) is None and reader.lookup(3)["env_steps"] == 80
    assert reader.newest()["version"] == 3 and reader.ahead_of(9)["version"] == 3 and reader.ahead_of(10) is None
    for version, updates, env_steps in ((3, 11, 90), (4, 9, 90), (4, 11, 70)):
        with pytest.raises(ValueError, match="step back"):
            again.append(version, updates, env_steps)
    again.append(4, 10, 80)        # equal counts: a resumed learner publishing its newest version's state again
    assert PolicyVersionLog(log.path).newest() | {"time_unix": 0} == {"version": 4, "updates": 10, "env_steps": 80,
                                                                      "time_unix": 0}


def test_progress_prints_eval_records_and_does_not_count_eval_episodes_as_training(tmp_path):
    (tmp_path / "logs").mkdir()
    (tmp_path / "logs" / "actor_0.log").write_text(ACTOR_LINE.format(id=1, steps=8, ret=1.5, ok=False, v=2))
    (tmp_path / "logs" / "actor_eval.log").write_text(ACTOR_LINE.format(id=1, steps=20, ret=9.0, ok=True, v=2))
    rounds = EvalRounds(tmp_path / "eval", PolicyVersionLog(tmp_path / VERSIONS_FILE),
                        load_section("train", preset="tiny", overrides={"eval_episodes": 1, "eval_every": 1}), 2)
    rounds.versions.append(2, updates=7, env_steps=8)
    rounds.record(summary(rounds.next_seed(2, lambda: 2), ret=9.0, success=True, stage=2))
    snap = GraphProgress(tmp_path).poll()
    assert set(snap.actors) == {"0"} and snap.env_steps == 8 and len(snap.evals) == 1
    assert "last eval v2 success 1.00" in format_progress(snap, 100, 1.0, 1.0)
    line = format_eval(snap.evals[0])
    assert "policy v2 (learner 7 updates, 8 env steps)" in line and "success 100%" in line, line


def test_graph_spec_adds_the_eval_pair_only_with_graph_eval(tmp_path):
    def programs(**train):
        settings = GraphSettings(task=TASK, actors=1, run_dir=tmp_path, presets={"train": "tiny"}, mae=ENCODER,
                                 resolution=RESOLUTION, section_overrides={"train": train} if train else {})
        return {p.name: p for p in graph_programs(settings, ROOT)}

    assert not [n for n in programs() if "eval" in n]
    with_eval = programs(graph_eval=True, eval_every=40)
    assert {"sim_eval", "reward_eval", "actor_eval"} <= set(with_eval)
    argv = " ".join(with_eval["actor_eval"].argv)
    assert f"__ns:={graph_names.EVAL_PAIR_NAMESPACE}" in argv and "mode:=eval" in argv
    assert "train.eval_every:=40" in argv and f"learner_versions:={tmp_path / 'learner' / VERSIONS_FILE}" in argv
    assert "mode:=eval" not in " ".join(with_eval["actor_0"].argv)


# ---- in process: the nodes -------------------------------------------------------------------------------------
def test_the_eval_actor_evaluates_published_versions_and_never_inserts(ros, tmp_path):
    replay_node = make_replay(ros, tmp_path, demos=1)
    replay = replay_node.replay
    learner = make_learner(ros, tmp_path)
    _, _, trainer = make_pair(ros, 0, tmp_path)
    _, _, evaluator = make_eval_pair(ros, tmp_path, **{"train.eval_every": 24, "train.eval_episodes": 2})
    assert evaluator.sender is None
    ros.spin_until(lambda: evaluator.rounds.records >= 2, timeout_s=600, what="two evaluation records")
    rows = [r for r in read_metrics(tmp_path / "eval" / "metrics.jsonl") if r["kind"] == "eval"]
    published = {r["version"]: r for r in map(json.loads, (tmp_path / "learner" / VERSIONS_FILE).read_text()
                                               .splitlines())}
    print(f"eval rows {rows}; trainer {trainer.counts}; learner {learner.calls} updates")
    assert len(rows) >= 2 and rows[0]["env_steps"] >= 24 and rows[1]["env_steps"] - rows[0]["env_steps"] >= 24
    for row in rows:
        assert published[row["policy_version"]]["updates"] == row["updates"] and row["episodes"] == 2
        assert 0.0 <= row["success_rate"] <= 1.0 and row["seed_first"] == 10_000
    assert rows[1]["policy_version"] > rows[0]["policy_version"]
    assert evaluator.counts["episodes"] >= 4 and evaluator.weights.version >= rows[1]["policy_version"]
    actors_in_replay = {json.loads(e["key"])[0] for e in replay.episodes if e["pool"] == "online"}
    assert actors_in_replay == {"pair0"} and replay_node.chunks.staged_chunks <= 3
    in_flight = 1
    assert replay_node.counts["inserts"] + replay_node.counts["duplicates"] <= trainer.sender.acked + in_flight


def make_eval_pair(ros, tmp_path, **train):
    from robohorizon_nodes.nodes.actor_node import ActorNode
    from robohorizon_nodes.nodes.reward_node import RewardNode
    from robohorizon_nodes.nodes.sim_node import SimNode

    ns = graph_names.EVAL_PAIR_NAMESPACE
    sim = ros.add(SimNode(context=ros.context, namespace=ns, parameter_overrides=params(
        resolution=RESOLUTION, max_steps=20, task=TASK)))
    reward = ros.add(RewardNode(context=ros.context, namespace=ns, parameter_overrides=params(
        run_dir=str(tmp_path / "reward_eval"), task=TASK, generate_on_start=True)))
    actor = ros.add(ActorNode(context=ros.context, namespace=ns, parameter_overrides=params(
        mae_run=ENCODER, run_dir=str(tmp_path / "actors"), task=TASK, preset="tiny", mode="eval",
        eval_dir=str(tmp_path / "eval"), learner_versions=str(tmp_path / "learner" / VERSIONS_FILE),
        **{"sim.resolution": RESOLUTION, "weights_poll_s": 1.0, "reward_wait_s": 2.0, "train.preset": "tiny"},
        **train)))
    return sim, reward, actor
