"""The one-process trainer: collector alignment and gated rewards, eval seeds, the loop's schedule and resume,
and `robohorizon train` end to end (tiny presets).

Real pieces: the PyBullet env (16 px for the in-process tests), the gated plan-compiler program, the Replay, the
world-model Learner/Policy. Fakes: a deterministic feature function instead of the KMV-MAE in the in-process tests
(the CLI tests pretrain a real tiny KMV-MAE for 3 steps), and a scripted policy where a trained one is not needed.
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

from robohorizon_nodes.config import ConfigError, load_section
from robohorizon_nodes.recognize.sandbox import run_reward_program as sandbox_run
from robohorizon_nodes.sim.env import RoboHorizonEnv
from robohorizon_nodes.train import demos as demo_io
from robohorizon_nodes.train.collect import Collector
from robohorizon_nodes.train.evaluate import check_disjoint, eval_seeds, evaluate
from robohorizon_nodes.train.rewards import run_reward_program, step_rewards


TASK = "phone_on_base"
REPO = Path(__file__).resolve().parent.parent
torch.set_num_threads(1)


@pytest.fixture(scope="module")
def demo_store(tmp_path_factory):
    """Three scripted-expert demos of the task at 64 px (the KMV-MAE's resolution; its pretraining holds 2 out)."""
    out = tmp_path_factory.mktemp("demos") / "store"
    demo_io.generate_demos(TASK, 3, out, 64, printer=lambda s: None)
    demos = demo_io.load_demo_store(out, TASK, with_images=False)
    prog = run_reward_program(TASK, demos, out.parent)        # the store labelled, as `robohorizon reward` does
    demo_io.label_store(out, TASK, prog, load_section("recognize"))
    return out


@pytest.fixture(scope="module")
def program(demo_store, tmp_path_factory):
    demos = demo_io.load_demo_store(demo_store, TASK, with_images=False)
    return run_reward_program(TASK, demos, tmp_path_factory.mktemp("prog"))


class RecordingEnv(RoboHorizonEnv):
    """The env, recording every task state it reports and every action it is given (independent of Episode)."""

    def reset(self, **kw):
        obs, info = super().reset(**kw)
        self.states, self.actions = [info["task_state"]], []
        return obs, info

    def step(self, action):
        out = super().step(action)
        self.actions.append(np.array(action, np.float32))
        self.states.append(out[-1]["task_state"])
        return out


class ScriptedPolicy:
    """Seeded random actions in sim units; counts resets."""

    def __init__(self, seed=0, max_delta_m=0.02):
        self.rng, self.m, self.resets = np.random.default_rng(seed), max_delta_m, 0

    def reset(self):
        self.resets += 1

    def act(self, feat, explore):
        assert feat.shape == (4, 8) and feat.dtype == np.float32
        xyz = self.rng.uniform(-self.m, self.m, 3)
        return np.array([*xyz, float(self.rng.random() > 0.5)], np.float32)


def fake_encoder(images):
    """Deterministic (N, 4, 8) features of (N, H, W, 3) uint8 frames (mean colour per image quadrant)."""
    n, h, w, _ = images.shape
    q = images.reshape(n, 2, h // 2, 2, w // 2, 3).mean(axis=(2, 4)).reshape(n, 4, 3) / 255.0
    return np.concatenate([q, q ** 2, np.ones((n, 4, 2))], axis=-1).astype(np.float32)


def small_env(cls=RoboHorizonEnv):
    return cls(TASK, load_section("sim", preset="cpu", overrides={"resolution": 16}))


def test_collector_episode_aligns_with_env_and_rewards_equal_the_gated_program(program):
    env = small_env(RecordingEnv)
    try:
        collector = Collector(env, fake_encoder, ScriptedPolicy(), rewards=step_rewards(program),
                              max_steps=12)
        episode = collector.run_episode(seed=1_000_000, explore=True)
    finally:
        env.close()
    assert len(episode) == 13 and len(env.actions) == 12
    # action[t] is the action taken after observation t; the last row is zeros (CONTRACT.md).
    np.testing.assert_array_equal(episode.action[:-1], np.stack(env.actions))
    np.testing.assert_array_equal(episode.action[-1], np.zeros(4, np.float32))
    # state[t] is the task state the env reported at step t, and reward[t] the program on exactly that state.
    names = episode.state_names
    env_states = np.array([[s[n] for n in names] for s in env.states], np.float32)
    np.testing.assert_array_equal(episode.state, env_states)
    result = sandbox_run(program.source, [(names, env_states)], cpu_seconds=5, memory_mb=512, timeout_s=20)
    assert result.ok, result.error
    np.testing.assert_allclose(episode.reward, result.rewards[0].astype(np.float32), rtol=0, atol=1e-6)
    assert np.ptp(episode.reward) > 0, "a constant reward cannot show the alignment"
    assert episode.meta["source"] == "policy" and episode.images.shape[1:] == (4, 16, 16, 3)
    # the clean features the actor saw, one per step, are what the replay is handed as copy 0
    np.testing.assert_array_equal(collector.last_front_feat, fake_encoder(episode.images[:, 0]))


def test_eval_seeds_are_disjoint_from_demo_seeds_and_are_the_ones_run(demo_store):
    cfg = load_section("train", preset="cpu")
    demo_seeds = [d.seed for d in demo_io.load_demo_store(demo_store, TASK, with_images=False)]
    assert demo_seeds == [0, 1, 2]
    seeds = eval_seeds(cfg.eval_seed_base, cfg.final_eval_episodes)
    assert len(seeds) >= 50 and min(seeds) >= 1_000 and len(set(seeds)) == len(seeds)
    check_disjoint(seeds, list(range(1_000)))          # `robohorizon demos --num 1000` would still not overlap
    with pytest.raises(ValueError, match="overlap"):
        check_disjoint(eval_seeds(0, 5), demo_seeds)
    with pytest.raises(ConfigError, match="eval_seed_base"):
        load_section("train", preset="cpu", overrides={"eval_seed_base": 10})
    env = small_env()
    try:
        policy = ScriptedPolicy()
        result = evaluate(Collector(env, fake_encoder, policy, max_steps=3), seeds[:3])
    finally:
        env.close()
    assert [e["seed"] for e in result["per_episode"]] == seeds[:3] and policy.resets == 3
    assert result["episodes"] == 3 and len(result["stage_reached"]) == 2 and result["steps_mean"] == 3


def tiny_mae(demo_store, out, steps):
    """A real KMV-MAE of the tiny train preset's sizes, pretrained for ``steps`` steps."""
    from robohorizon_nodes.sense.pretrain_data import build_pretrainer

    overrides = {"stem_channels": [4, 8, 16, 16], "width": 16, "encoder_depth": 1, "decoder_width": 16,
                 "decoder_depth": 1, "heads": 2, "batch_size": 2, "warmup_steps": 1, "log_every": 1,
                 "image_every": 1000, "checkpoint_every": 1000, "steps": steps, "threads": 1}
    build_pretrainer(load_section("sense", preset="cpu", overrides=overrides), [str(demo_store)], [TASK],
                     out).train(steps, progress=False)
    return out


def _run_cli(*args, timeout=240):
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(REPO))
    return subprocess.run([sys.executable, "-m", "robohorizon_nodes.cli.main", "train", "--in-process",
                           "--task", TASK, "--preset", "tiny", *args], capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=REPO)


def test_cli_end_to_end_resume_and_refusing_to_clobber(demo_store, tmp_path):
    """No --mae: pretrains the cpu-preset KMV-MAE for 3 steps first; 24 env steps; then --resume to 40."""
    out = tmp_path / "run"
    first = _run_cli("--demos", str(demo_store), "--out", str(out))
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    assert (out / "checkpoint" / "learner.pt").is_file() and (out / "kmv_mae" / "checkpoint.pt").is_file()
    assert "upd/s" in first.stdout and "env/s" in first.stdout
    rows = [json.loads(line) for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert {"episode", "progress", "eval"} <= {r["kind"] for r in rows}
    result = json.loads((out / "eval.json").read_text())
    assert result["episodes"] == 2 and result["env_steps"] == 24 and result["seeds"] == [10_000, 10_001]
    assert (out / "curve.png").stat().st_size > 1000 and any((out / "tb").iterdir())
    state = json.loads((out / "loop_state.json").read_text())
    # tiny: 2 demo-only updates, then one per 8 env steps -> 2 + 24 // 8
    assert (state["env_steps"], state["updates"], state["pretrain_updates"]) == (24, 5, 2)

    again = _run_cli("--demos", str(demo_store), "--out", str(out))
    assert again.returncode == 2 and "not empty" in again.stderr and "--resume" in again.stderr

    resumed = _run_cli("--out", str(out), "--resume", "--steps", "40")
    assert resumed.returncode == 0, resumed.stdout[-3000:] + resumed.stderr[-3000:]
    assert "[resume]" in resumed.stdout and "24 env steps, 5 updates" in resumed.stdout
    state = json.loads((out / "loop_state.json").read_text())
    assert (state["env_steps"], state["updates"], state["pretrain_updates"]) == (40, 7, 2)
    assert json.loads((out / "eval.json").read_text())["env_steps"] == 40


def _finished_demo_only_run(demo_store, tmp_path):
    """A world-model run on demos alone, finished and evaluated at the tiny preset's 2 updates: (its CLI args, dir)."""
    mae = tiny_mae(demo_store, tmp_path / "mae", steps=1)
    out = tmp_path / "run"
    args = ("--mae", str(mae), "--demos", str(demo_store), "--out", str(out), "--steps", "0")
    first = _run_cli(*args)
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    assert json.loads((out / "eval.json").read_text())["updates"] == 2
    return args, out


def test_a_demo_only_world_model_run_resumed_with_more_pretrain_updates_trains_them_and_evaluates_again(
        demo_store, tmp_path):
    args, out = _finished_demo_only_run(demo_store, tmp_path)
    first = json.loads((out / "run.json").read_text())
    more = _run_cli(*args, "--resume", "--set", "pretrain_updates=4", "--agent-set", "agent.bc_scale=10")
    assert more.returncode == 0, more.stdout[-3000:] + more.stderr[-3000:]
    state = json.loads((out / "loop_state.json").read_text())
    assert (state["env_steps"], state["updates"], state["pretrain_updates"]) == (0, 4, 4)
    assert json.loads((out / "eval.json").read_text())["updates"] == 4
    # run.json follows what the checkpoint trained under last, and keeps what the first segment ran with
    run = json.loads((out / "run.json").read_text())
    assert run["config"]["pretrain_updates"] == 4 and run["agent_config"]["overrides"]["agent"]["bc_scale"] == 10
    (resume,) = run["resumes"]
    assert resume["at"] == {"env_steps": 0, "updates": 2, "episodes": 0}
    assert resume["changed"]["config.pretrain_updates"] == [first["config"]["pretrain_updates"], 4]
    assert resume["changed"]["agent_config.overrides.agent.bc_scale"] == [None, 10]
    assert "[resume] run.json: changed since the last start" in more.stdout
    same = _run_cli(*args, "--resume", "--set", "pretrain_updates=4", "--agent-set", "agent.bc_scale=10")
    assert same.returncode == 0, same.stdout[-3000:] + same.stderr[-3000:]
    assert len(json.loads((out / "run.json").read_text())["resumes"]) == 1   # nothing changed: nothing recorded


def test_final_eval_episodes_0_evaluates_nothing_and_drops_an_earlier_segments_eval_json(demo_store, tmp_path):
    """run.sh's trainer leaves the evaluation to `robohorizon eval`; a stale eval.json would describe a policy that
    is no longer the checkpoint's."""
    args, out = _finished_demo_only_run(demo_store, tmp_path)
    more = _run_cli(*args, "--resume", "--set", "pretrain_updates=4", "--set", "final_eval_episodes=0")
    assert more.returncode == 0, more.stdout[-3000:] + more.stderr[-3000:]
    assert "no final evaluation" in more.stdout and "[eval final]" not in more.stdout
    assert not (out / "eval.json").exists()
    state = json.loads((out / "loop_state.json").read_text())
    assert (state["updates"], state["finished"]) == (4, True) and (out / "checkpoint" / "learner.pt").is_file()
    bad = _run_cli(*args, "--resume", "--set", "final_eval_episodes=-1")
    assert bad.returncode == 2 and "final_eval_episodes" in bad.stderr


def test_cli_bc_baseline_and_bad_input(demo_store, tmp_path):
    cfg = load_section("train", preset="tiny")
    mae = tiny_mae(demo_store, tmp_path / "mae", steps=2)
    out = tmp_path / "bc"
    done = _run_cli("--agent", "bc", "--mae", str(mae), "--demos", str(demo_store), "--out", str(out))
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-3000:]
    result = json.loads((out / "eval.json").read_text())
    assert result["agent"] == "bc" and result["env_steps"] == 0 and result["updates"] == cfg.bc_updates
    assert not any(json.loads(r)["kind"] == "episode" for r in (out / "metrics.jsonl").read_text().splitlines())
    bad = _run_cli("--mae", str(tmp_path / "nowhere"), "--demos", str(demo_store), "--out", str(tmp_path / "x"))
    assert bad.returncode == 2 and "no checkpoint.pt" in bad.stderr and "Traceback" not in bad.stderr
    bad = _run_cli("--set", "train_ratio=0", "--out", str(tmp_path / "y"))
    assert bad.returncode == 2 and "train_ratio" in bad.stderr


def test_sigint_leaves_a_resumable_run(demo_store, tmp_path):
    """SIGINT during the RL phase: exit 130 after a checkpoint; --resume continues from those counters."""
    import signal
    import time

    cfg = load_section("train", preset="tiny")
    mae = tiny_mae(demo_store, tmp_path / "mae", steps=1)
    out = tmp_path / "run"
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(REPO))
    cmd = [sys.executable, "-m", "robohorizon_nodes.cli.main", "train", "--in-process", "--task", TASK,
           "--preset", "tiny",
           "--mae", str(mae), "--demos", str(demo_store), "--out", str(out), "--steps", "100000"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=REPO)
    try:
        deadline = time.monotonic() + 180
        for line in proc.stdout:
            if line.startswith("[rl]") or time.monotonic() > deadline:
                break
        proc.send_signal(signal.SIGINT)
        rest, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert "--resume" in err
    state = json.loads((out / "loop_state.json").read_text())
    assert state["env_steps"] > 0 and not state["finished"] and state["updates"] >= cfg.pretrain_updates
    resumed = _run_cli("--out", str(out), "--resume", "--steps", str(state["env_steps"] + 8))
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    assert f"[resume] {out}: {state['env_steps']} env steps, {state['updates']} updates" in resumed.stdout
    after = json.loads((out / "loop_state.json").read_text())
    assert after["env_steps"] == state["env_steps"] + 8 and after["finished"]
