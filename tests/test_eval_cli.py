"""`robohorizon eval` and `robohorizon table`: the evaluator on scripted policies, held-out seeds, both kinds of run
directory, the results table, rollout videos, bad input.

Real pieces: the PyBullet env, the Collector and evaluate() the trainer uses, the scripted expert, a real tiny
in-process run (`robohorizon train --in-process --preset tiny --mae random:0`), and a graph run directory written by
the graph's own writers (run_record, graph_spec + supervisor_config, a Learner checkpoint in learner_node's format,
the actors' DurableCounter) without starting ROS. Hand-made: only the result JSONs of the table tests.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from robohorizon_nodes.cli.main import main as cli_main
from robohorizon_nodes.config import load_section
from robohorizon_nodes.sim.env import RoboHorizonEnv
from robohorizon_nodes.train import demos as demo_io
from robohorizon_nodes.train.collect import Collector
from robohorizon_nodes.train.evaluate import check_disjoint, eval_seeds, evaluate
from robohorizon_nodes.train.reference_policies import ScriptedExpertPolicy, UniformRandomPolicy
from robohorizon_nodes.results.results_table import FURNITUREBENCH_TASKS, build_table, load_results, task_class
from robohorizon_nodes.results.run_dirs import IN_PROCESS_CHECKPOINT, RunDirError, open_replay, read_run
from robohorizon_nodes.results.run_eval import RESULT_FORMAT, aggregate, evaluate_run, save_result

TASK = "phone_on_base"
REPO = Path(__file__).resolve().parent.parent
torch.set_num_threads(1)


def no_features(images):
    """The reference policies ignore features; a constant (N, 1, 1) keeps the Collector's encoder call cheap."""
    return np.zeros((len(images), 1, 1), np.float32)


def small_env(resolution=16):
    return RoboHorizonEnv(TASK, load_section("sim", preset="cpu", overrides={"resolution": resolution}))


# ---- the evaluator on scripted policies ------------------------------------------------------------------------

def test_expert_scores_at_least_95_percent_and_uniform_random_about_0_on_a_short_task():
    env = small_env()
    try:
        seeds = eval_seeds(10_000, 8)
        expert = evaluate(Collector(env, no_features, ScriptedExpertPolicy(env)), seeds)
        random = evaluate(Collector(env, no_features, UniformRandomPolicy(env.cfg.max_delta_m, seed=0)), seeds[:4])
    finally:
        env.close()
    assert expert["episodes"] == 8 and [e["seed"] for e in expert["per_episode"]] == seeds
    assert expert["success_rate"] >= 0.95, expert["per_episode"]
    assert expert["stage_reached"] == [1.0, 1.0]                # both stages, in every episode
    assert expert["steps_mean"] < 200                           # success ends the episode before the step limit
    assert random["success_rate"] <= 0.25 and random["max_stage_mean"] < 1.0, random["per_episode"]
    assert random["steps_mean"] == 200                          # ran to the task's limit, not cut short


def test_rollout_video_has_one_tiled_frame_per_step_with_the_overlay(tmp_path):
    import cv2

    from robohorizon_nodes.results.rollout_video import rollout_frame, write_rollout_video

    env = small_env(resolution=32)
    try:
        episode = Collector(env, no_features, ScriptedExpertPolicy(env), max_steps=12).run_episode(10_000, False)
    finally:
        env.close()
    path = write_rollout_video(episode, tmp_path / "v" / "ep.mp4", num_stages=2, scale=2)
    capture = cv2.VideoCapture(str(path))
    frames = []
    while True:
        ok, frame = capture.read()
        if not ok:
            break
        frames.append(frame)
    capture.release()
    assert len(frames) == len(episode) == 13
    expected = rollout_frame(episode, 0, num_stages=2, scale=2)
    assert frames[0].shape == expected.shape == (58 + 2 * 2 * 32, 2 * 2 * 32, 3)
    # the tiled front view (top left, under the text band) is the episode's front image, upscaled
    front = cv2.cvtColor(frames[0], cv2.COLOR_BGR2RGB)[58 + 20:58 + 64, 20:64].astype(int)
    reference = np.repeat(np.repeat(episode.images[0, 0], 2, 0), 2, 1)[20:64, 20:64].astype(int)
    assert np.abs(front - reference).mean() < 12              # mp4v is lossy
    assert (tmp_path / "v" / "ep.png").is_file() and not list((tmp_path / "v").glob("*.tmp.*"))


# ---- seeds -----------------------------------------------------------------------------------------------------

def test_check_disjoint_names_demo_and_training_episode_overlaps():
    check_disjoint(eval_seeds(10_000, 50), range(50), range(1_000_000, 1_302_000))
    with pytest.raises(ValueError, match="demo seeds"):
        check_disjoint(eval_seeds(0, 5), [3, 4, 5])
    with pytest.raises(ValueError, match="training-episode seeds: \\[1000001"):
        check_disjoint(eval_seeds(1_000_001, 5), [0, 1], range(1_000_000, 1_000_100))
    with pytest.raises(ValueError, match="training-episode"):
        check_disjoint([7], [], [7])


# ---- run directories -------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def demo_store(tmp_path_factory):
    out = tmp_path_factory.mktemp("demos") / "store"
    demo_io.generate_demos(TASK, 3, out, 64, printer=lambda s: None)
    return out


@pytest.fixture(scope="module")
def in_process_run(demo_store, tmp_path_factory):
    """A real `robohorizon train --in-process` run: tiny preset, random MAE, 24 env steps, its own 2-episode eval."""
    out = tmp_path_factory.mktemp("inproc") / "run"
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(REPO))
    done = subprocess.run([sys.executable, "-m", "robohorizon_nodes.cli.main", "train", "--in-process", "--task", TASK,
                           "--preset", "tiny", "--mae", "random:0", "--demos", str(demo_store), "--out", str(out)],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def graph_run(demo_store, tmp_path_factory):
    """A graph run directory as start_graph.sh + the nodes leave it: the run record, supervisord.conf (actor 0 with
    seed_base 1,000,000), learner/learner.pt in learner_node's format, actor0 at episode id 3, reward_0's program."""
    from robohorizon_nodes.act.learner import Learner
    from robohorizon_nodes.data.atomic import atomic_torch_save
    from robohorizon_nodes.graph.durable_counter import DurableCounter
    from robohorizon_nodes.graph.graph_spec import GraphSettings, graph_programs
    from robohorizon_nodes.graph.launcher import node_environment
    from robohorizon_nodes.graph.run_record import resolve_sections, write_run_record
    from robohorizon_nodes.graph.supervisor_config import render_supervisord_conf
    from robohorizon_nodes.sense.front_encoder import FrontEncoder
    from robohorizon_nodes.train.rewards import run_reward_program

    run = tmp_path_factory.mktemp("graph") / "run"
    choices = resolve_sections("tiny")
    settings = GraphSettings(task=TASK, actors=1, run_dir=run, mae="random:0", demos=demo_store,
                             presets={n: c.preset for n, c in choices.items()}, resolution=64)
    env = node_environment(run)
    programs = graph_programs(settings, REPO)
    (run / "logs").mkdir(parents=True)
    (run / "supervisord.conf").write_text(render_supervisord_conf(programs, run, env=env, workdir=REPO,
                                                                  identifier="robohorizon:test"))
    write_run_record(run, choices, {k: v for k, v in vars(settings).items()} | {"programs": [p.name for p in programs]},
                     REPO)
    feat_shape = FrontEncoder.from_spec("random:0").feat_shape
    learner = Learner(load_section("agent", preset="tiny"), feat_shape, 0)
    state = learner.state_dict()
    state["graph"] = {"env_steps": 24, "version": 2}
    (run / "learner").mkdir()
    atomic_torch_save(state, run / "learner" / "learner.pt")
    counter = DurableCounter(run / "actors" / "actor0" / "episode_id.json")
    for _ in range(3):
        counter.next()
    demos = demo_io.load_demo_store(demo_store, TASK, with_images=False)
    run_reward_program(TASK, demos, run / "reward" / "pair0" / TASK)
    (run / "logs" / "learner.log").write_text(
        "[INFO] [1797292882.980156401] [robohorizon.learner_node]: learner_node ready\n"
        "[INFO] [1797292942.980156401] [robohorizon.learner_node]: updates 0 (+0 in 10 s), env steps 24, version 2, "
        "waiting for data 0% of the time\n")
    return run


@pytest.mark.slow
def test_in_process_run_reevaluated_gives_the_trainers_own_final_evaluation(in_process_run):
    info = read_run(in_process_run)
    state = json.loads((in_process_run / "loop_state.json").read_text())
    assert info.kind == "in-process" and info.agent == "dreamer" and info.task == TASK
    assert info.budget["env_steps"] == state["env_steps"] == 24 and info.budget["updates"] == state["updates"]
    assert info.demo_seeds == [0, 1, 2]
    started = range(1_000_000, 1_000_000 + state["episodes_started"])
    assert set(started) <= set(info.training_seeds) and len(started) >= 3
    result = evaluate_run(in_process_run, episodes=2, seed_base=10_000)
    own = json.loads((in_process_run / "eval.json").read_text())      # the trainer's final eval: same seeds
    assert result["format"] == RESULT_FORMAT and result["kind"] == "in-process"
    assert result["eval"]["per_episode"] == own["per_episode"]         # the rebuilt policy is the trained one
    assert result["reward_source"]["is_plan_compiler_program"] and result["reward_source"]["backend"] == "offline"
    assert result["budget"]["source"] == "loop_state.json" and result["checkpoint"]["updates"] == state["updates"]
    assert result["inputs"] == {"demos": 3, "mae_steps": None}          # a random encoder: no pretraining steps
    assert result["run_dir"] == str(in_process_run) and result["demos"] == str(info.demos)  # outside the repo
    assert result["mae"] == "random:0"                                  # a spec that names no path stays as it is
    with pytest.raises(ValueError, match="training-episode seeds: \\[1000001"):
        evaluate_run(in_process_run, episodes=2, seed_base=1_000_001)   # before any episode runs
    with pytest.raises(ValueError, match="demo seeds"):
        evaluate_run(in_process_run, episodes=2, seed_base=2)


def test_a_runs_own_replay_opens_read_only_with_its_preset_for_tools_that_sample_it(in_process_run, tmp_path):
    info = read_run(in_process_run)
    replay = open_replay(info)
    state = json.loads((in_process_run / "loop_state.json").read_text())
    assert len(replay) == 3 + state["episodes"] and replay.storage.read_only
    batch = replay.sample(2, 4, demo_only=True, rng=np.random.default_rng(0))
    assert batch["feat"].shape[:2] == (2, 4) and batch["is_demo"].all()
    bare = tmp_path / "bare"
    bare.mkdir()
    (bare / "run.json").write_text((in_process_run / "run.json").read_text())
    for name in ("loop_state.json", "reward_program.py"):
        (bare / name).write_text((in_process_run / name).read_text())
    (bare / "checkpoint").mkdir()
    (bare / "checkpoint" / "learner.pt").write_bytes((in_process_run / "checkpoint" / "learner.pt").read_bytes())
    with pytest.raises(RunDirError, match="no replay/manifest.json"):
        open_replay(read_run(bare))


@pytest.mark.slow
def test_a_run_inside_the_repository_is_recorded_relative_to_it(in_process_run, monkeypatch):
    from robohorizon_nodes.results import recorded_paths

    monkeypatch.setattr(recorded_paths, "REPO_ROOT", in_process_run.parent)    # as if the run lay in a checkout
    result = evaluate_run(in_process_run, episodes=1, seed_base=10_000)
    assert result["run_dir"] == "run" and result["checkpoint"]["path"] == f"run/{IN_PROCESS_CHECKPOINT}"
    assert Path(result["demos"]).is_absolute()                          # the demos lie outside that checkout


def test_graph_run_seeds_budget_and_reward_source_come_from_its_record(graph_run):
    info = read_run(graph_run)
    assert info.kind == "graph" and info.task == TASK and info.mae == "random:0" and info.preset == "tiny"
    assert info.training_seeds == [1_000_001, 1_000_002, 1_000_003]   # actor0: seed_base + episode ids 1..3
    assert info.demo_seeds == [0, 1, 2]
    assert info.budget["env_steps"] == 24 and info.budget["updates"] == 0 and info.budget["wall_s"] == 60.0
    assert info.train_cfg.max_episode_steps == 8                      # the tiny preset the graph ran
    assert info.reward_source["is_plan_compiler_program"]
    with pytest.raises(ValueError, match="training-episode seeds: \\[1000003\\]"):
        evaluate_run(graph_run, episodes=2, seed_base=1_000_002 + 1)
    result = evaluate_run(graph_run, episodes=1, seed_base=1_000_004, agent="robohorizon")
    assert result["kind"] == "graph" and result["agent"] == "robohorizon" and result["trainer_agent"] == "dreamer"
    assert result["eval"]["episodes"] == 1 and result["eval"]["per_episode"][0]["steps"] == 8
    assert result["eval"]["max_episode_steps"] == 8


def write_replay(root, seeds, capacity_steps):
    """A replay (the real core, 10-step episodes) that committed one online episode per seed, in order; with a
    capacity under 10 x len(seeds) steps the oldest are evicted from its manifest's entries."""
    from tests.test_data_replay import make_episode, open_replay

    replay = open_replay(root, capacity_steps=capacity_steps)
    for i, seed in enumerate(seeds):
        replay.insert(make_episode(10, tag=i, seed=seed), demo=False, key=f"online-{seed}")
    return sorted(int(e["seed"]) for e in replay.episodes)


def test_seeds_of_episodes_the_replay_evicted_are_still_refused_for_evaluation(graph_run, tmp_path):
    """Actors of another host (seed_base 3,000,000: not in this run's supervisord.conf or actor counters) whose
    oldest episodes the replay evicted: their seeds are in no listed entry, only in the replay's durable record."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(graph_run, run)
    listed = write_replay(run / "replay", [3_000_001, 3_000_002, 3_000_003], capacity_steps=20)
    assert listed == [3_000_002, 3_000_003]                          # 3,000,001 was evicted
    assert {3_000_001, 3_000_002, 3_000_003} <= set(read_run(run).training_seeds)
    with pytest.raises(ValueError, match="training-episode seeds: \\[3000001\\]"):
        evaluate_run(run, episodes=1, seed_base=3_000_001)


def test_an_in_process_runs_started_episodes_are_refused_even_when_its_replay_never_held_them(graph_run, tmp_path):
    """The loop's durable counter (loop_state.json ``episodes_started``) counts an episode the replay never got (the
    run stopped while it ran) and one the replay evicted."""
    from robohorizon_nodes.act.learner import Learner
    from robohorizon_nodes.sense.front_encoder import FrontEncoder
    from robohorizon_nodes.train.config import TrainConfig

    run = tmp_path / "inproc"
    base = TrainConfig().train_seed_base
    (run / "checkpoint").mkdir(parents=True)
    Learner(load_section("agent", preset="tiny"), FrontEncoder.from_spec("random:0").feat_shape, 0).save(
        run / IN_PROCESS_CHECKPOINT)
    (run / "reward_program.py").write_bytes((graph_run / "reward" / "pair0" / TASK / "reward_program.py").read_bytes())
    (run / "run.json").write_text(json.dumps({"task": TASK, "agent": "dreamer", "mae": "random:0", "config": {}}))
    (run / "loop_state.json").write_text(json.dumps({"env_steps": 30, "updates": 0, "episodes_started": 4}))
    assert write_replay(run / "replay", [base, base + 1, base + 2], capacity_steps=20) == [base + 1, base + 2]
    assert set(read_run(run).training_seeds) == {base, base + 1, base + 2, base + 3}
    for seed in (base, base + 3):                                    # evicted; started but never inserted
        with pytest.raises(ValueError, match=f"training-episode seeds: \\[{seed}\\]"):
            evaluate_run(run, episodes=1, seed_base=seed)


def test_bad_run_dirs_give_one_clear_line_and_exit_2(tmp_path, capsys, graph_run):
    import shutil

    assert cli_main(["eval", "--run", str(tmp_path / "missing")]) == 2
    assert "no such directory" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert cli_main(["eval", "--run", str(tmp_path / "empty")]) == 2
    assert "not a training run" in capsys.readouterr().err
    broken = tmp_path / "broken"
    shutil.copytree(graph_run, broken, ignore=shutil.ignore_patterns("learner.pt"))
    with pytest.raises(RunDirError, match="no policy checkpoint learner/learner.pt"):
        read_run(broken)
    assert cli_main(["eval", "--run", str(graph_run), "--run", str(broken), "--episodes", "1",
                     "--seed-base", "2000000"]) == 2
    err = capsys.readouterr()
    assert "no policy checkpoint" in err.err and "success" not in err.out   # refused before evaluating the good one
    (broken / "run.json").write_text(json.dumps({"task": TASK, "agent": "dreamer", "mode": "in-process"}))
    (broken / "config.yaml").unlink()
    with pytest.raises(RunDirError, match="no 'mae'"):
        read_run(broken)


@pytest.mark.slow
def test_train_refuses_eval_seeds_inside_the_range_its_online_episodes_will_use(demo_store, tmp_path):
    """Online episode i starts from train_seed_base + i: 200,000 env steps can reach 1,100,000 (eval_seed_base)."""
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(REPO))
    done = subprocess.run([sys.executable, "-m", "robohorizon_nodes.cli.main", "train", "--in-process", "--task", TASK,
                           "--preset", "tiny", "--mae", "random:0", "--demos", str(demo_store), "--out",
                           str(tmp_path / "run"), "--steps", "200000", "--set", "eval_seed_base=1100000"],
                          capture_output=True, text=True, env=env, cwd=REPO, timeout=300)
    assert done.returncode == 2, done.stderr[-2000:]
    assert "evaluation seeds overlap training-episode seeds: [1100000" in done.stderr
    assert not (tmp_path / "run" / "replay").exists()            # refused before any training work


# ---- the results table -----------------------------------------------------------------------------------------

def record(task, agent, success, seed, run=None, episodes=50, env_steps=20_000):
    return {"format": RESULT_FORMAT, "run_dir": f"/runs/{run or f'{task}_{agent}_{seed}'}",
            "run_name": run or f"{task}_{agent}_{seed}", "kind": "in-process", "task": task, "agent": agent,
            "preset": "cpu", "training_seed": seed, "evaluated_at": "2026-12-15T01:00:00+00:00",
            "budget": {"env_steps": env_steps, "updates": 1_250, "wall_s": 3_600.0},
            "reward_source": {"label": "offline plan compiler"}, "success_ci95": [0.0, 0.1],
            "eval": {"episodes": episodes, "success_rate": success, "max_stage_mean": 0.5}}


def test_table_layout_mean_std_over_seeds_and_missing_cells_left_empty(tmp_path):
    records = [record("phone_on_base", "robohorizon", s, i) for i, s in enumerate((0.10, 0.20, 0.30))]
    records += [record("phone_on_base", "mv_mwm", 0.04, 0), record("put_item_in_drawer", "robohorizon", 0.0, 0)]
    for i, r in enumerate(records[1:]):
        (tmp_path / f"r{i}.json").write_text(json.dumps(r))
    saved = save_result(records[0], tmp_path)              # what `eval --results` writes
    assert saved.name.startswith("phone_on_base__robohorizon__phone_on_base_robohorizon_0_")
    table = build_table(load_results(tmp_path), generated_at="T")
    lines = table.splitlines()
    header = next(line for line in lines if line.startswith("| task |"))
    assert header == "| task | stages | robohorizon | mv_mwm | mae_wm | clip_wm |"   # the paper's agent order,
    assert "cannot be downloaded" in table                 # then the two that need weights, saying so
    rows = [line for line in lines if line.startswith("| ") and " | " in line][:17]
    names = [line.split(" | ")[0][2:] for line in rows[1:16]]
    assert names == ["phone_on_base", "take_umbrella_out_of_stand", "put_rubbish_in_bin", "stack_wine",
                     "**Short avg.**", "take_shoes_out_of_box", "put_shoes_in_box", "empty_container",
                     "put_books_on_bookshelf", "put_item_in_drawer", "slide_cabinet_open_and_place_cups",
                     "lamp", "round_table", "cabinet", "**Long avg.**"]  # the paper's 9 long: 6 RLBench, 3 Furniture
    weights = " needs weights | needs weights |"
    assert "| phone_on_base | 2 | 20.0 ± 10.0 (n=3) | 4.0 (n=1) |" + weights in lines   # sample std, 3 seeds
    assert "| stack_wine | 2 |  |  |  |  |" in lines                         # no run: empty, not 0
    assert "| put_item_in_drawer | 4 | 0.0 (n=1) |  |" + weights in lines
    assert "| **Short avg.** | | **20.0** (1/4 tasks) | **4.0** (1/4 tasks) |  |  |" in lines
    assert "| **Long avg.** | | **0.0** (1/9 tasks) |  |  |  |" in lines
    assert "20,000 env steps, 1,250 learner updates, 60 min wall per run" in table     # the budget in the header
    assert table.count("offline plan compiler") >= 5 and "r0.json" in table          # every run listed, with its JSON


def test_table_counts_a_reevaluated_run_once_and_refuses_foreign_json(tmp_path, capsys):
    old, new = record(TASK, "robohorizon", 0.5, 0, run="a"), record(TASK, "robohorizon", 0.1, 0, run="a")
    new["evaluated_at"] = "2026-12-15T02:00:00+00:00"
    (tmp_path / "old.json").write_text(json.dumps({"format": "robohorizon-eval/1", "runs": [old]}))
    (tmp_path / "new.json").write_text(json.dumps(new))
    assert cli_main(["table", "--results", str(tmp_path)]) == 0
    table = (tmp_path / "TABLE.md").read_text()
    assert "| phone_on_base | 2 | 10.0 (n=1) |" in table
    (tmp_path / "again.json").write_text(json.dumps(record(TASK, "robohorizon", 0.3, 0, run="b")))
    assert cli_main(["table", "--results", str(tmp_path)]) == 0
    assert "| phone_on_base | 2 | 20.0 ± 14.1 (n=2; only 1 distinct training seed(s)) |" in \
        (tmp_path / "TABLE.md").read_text()                          # two runs of one seed are not two seeds
    rows = aggregate([record(TASK, "a", 0.1, 0), record(TASK, "a", 0.3, 0)])
    assert rows[0]["n"] == 2 and abs(rows[0]["success_mean"] - 0.2) < 1e-9 and rows[0]["duplicate_training_seeds"] == [0]
    (tmp_path / "other.json").write_text(json.dumps({"hello": 1}))
    assert cli_main(["table", "--results", str(tmp_path)]) == 2
    assert "not a `robohorizon eval` result" in capsys.readouterr().err


def test_short_tasks_are_the_papers_four_and_the_two_stage_tasks():
    from robohorizon_nodes.sim.tasks import TASKS

    short = [t for t in TASKS if task_class(t) == "short"]
    assert short == ["phone_on_base", "take_umbrella_out_of_stand", "put_rubbish_in_bin", "stack_wine"]
    long = [t for t in TASKS if t not in short]
    assert all(task_class(t) == "long" for t in long) and len(long) == 9     # 6 RLBench + 3 FurnitureBench
    assert set(FURNITUREBENCH_TASKS) <= set(long)


def test_table_shows_stage_by_stage_where_runs_stop_and_the_stage_plot_reads_training_episodes(tmp_path):
    run = tmp_path / "drawer_run"
    run.mkdir()
    episodes = [{"kind": "episode", "env_steps": 300 * (i + 1), "max_stage": float(i % 3), "return": 1.0,
                 "success": 0.0} for i in range(12)]
    (run / "metrics.jsonl").write_text("".join(json.dumps(e) + "\n" for e in episodes))
    r = record("put_item_in_drawer", "robohorizon", 0.0, 0, run="drawer_run")
    r["run_dir"], r["horizon"] = str(run), 4
    r["eval"]["stage_reached"] = [0.3, 0.05, 0.0, 0.0]
    r["inputs"] = {"demos": 50, "mae_steps": 400}
    (tmp_path / "r.json").write_text(json.dumps(r))
    table = build_table(load_results(tmp_path), generated_at="T")
    assert "| 0.50 | 30 / 5 / 0 / 0 | offline plan compiler |" in table    # stage 1 in 30%, stage 2 in 5%, ...
    assert "50 expert demos, encoder pretrained 400 steps" in table
    from robohorizon_nodes.results.stage_plot import trailing_mean, training_stages

    steps, stage, returns = training_stages(run)
    assert list(steps[:3]) == [300, 600, 900] and list(stage[:3]) == [0, 1, 2] and list(returns[:2]) == [1.0, 1.0]
    assert np.allclose(trailing_mean(np.array([0.0, 2.0, 4.0]), window=2), [0.0, 1.0, 3.0])
    assert cli_main(["table", "--results", str(tmp_path), "--stages"]) == 0
    png = tmp_path / "stages.png"
    assert png.is_file() and png.read_bytes()[:4] == b"\x89PNG"


def test_stage_plot_tells_two_seeds_of_one_agent_apart_by_line_style_and_hatch(tmp_path, monkeypatch):
    import matplotlib.figure

    for seed in (0, 1):
        run = tmp_path / f"seed{seed}"
        run.mkdir()
        (run / "metrics.jsonl").write_text("".join(json.dumps(
            {"kind": "episode", "env_steps": 100 * (i + 1), "max_stage": 1.0, "return": 1.0}) + "\n" for i in range(3)))
        r = record("take_umbrella_out_of_stand", "robohorizon", 0.1, seed, run=f"seed{seed}")
        r["run_dir"], r["horizon"] = str(run), 2
        r["eval"]["stage_reached"] = [0.2, 0.1]
        (tmp_path / f"r{seed}.json").write_text(json.dumps(r))
    figures = []
    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", lambda self, *a, **k: figures.append(self))
    from robohorizon_nodes.results.stage_plot import plot_stage_profiles

    plot_stage_profiles(load_results(tmp_path), tmp_path / "stages.png")
    ax_bar, ax_train, ax_return = figures[0].axes[:3]
    for ax in (ax_train, ax_return):
        styles = [line.get_linestyle() for line in ax.lines]
        colours = [line.get_color() for line in ax.lines]
        assert len(styles) == 2 and styles[0] != styles[1] and colours[0] == colours[1]
    assert len({p.get_hatch() or "" for p in ax_bar.patches}) == 2


def test_encoder_steps_come_from_the_run_when_it_pretrained_the_encoder_else_from_the_encoders_eval(tmp_path):
    import dataclasses

    from robohorizon_nodes.train.config import TrainConfig
    from robohorizon_nodes.results.run_eval import mae_steps

    run = tmp_path / "run"
    (run / "kmv_mae").mkdir(parents=True)
    (tmp_path / "shared_mae").mkdir()
    (tmp_path / "shared_mae" / "eval.json").write_text(json.dumps({"step": 4000}))
    info = dataclasses.make_dataclass("Info", ["mae", "run_dir", "train_cfg"])
    cfg = dataclasses.replace(TrainConfig(), mae_steps=400)
    assert mae_steps(info(run / "kmv_mae", run, cfg)) == 400
    assert mae_steps(info(tmp_path / "shared_mae", run, cfg)) == 4000
    assert mae_steps(info("random:0", run, cfg)) is None
