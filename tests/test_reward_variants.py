"""The reward variants the results table compares (RecognizeConfig.reward_variant), each through the same gate:
``manual`` (hand-written per task, MV-MWM style), ``sparse`` (success only) and ``stepwise`` (the staged program
without its stage bonuses, the paper's SPA-driven baselines), on real expert demos of every registered task."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from robohorizon_nodes.recognize.config import RecognizeConfig
from robohorizon_nodes.recognize import hand_rewards
from robohorizon_nodes.recognize.hand_rewards import manual_reward_source
from robohorizon_nodes.recognize.label import gated_offline_program, label_episodes
from robohorizon_nodes.recognize.stepwise import stage_bonus_of, without_stage_bonus
from tests.recognize_demos import expert_demos, registered_tasks, task_spec

TASKS = registered_tasks()
# Tasks with a hand-written reward in config/rewards/manual/ (all 13: the ten RLBench analogues and the three
# furniture-assembly tasks); a task without one is refused by name (test below).
MANUAL_TASKS = [t for t in TASKS if (hand_rewards.MANUAL_DIR / f"{t}.py").is_file()]


def _program(task: str, variant: str):
    return gated_offline_program(task, list(expert_demos(task)), RecognizeConfig(reward_variant=variant))


def test_the_ten_rlbench_analogues_have_manual_rewards_and_a_task_without_one_is_refused_by_name():
    assert len(MANUAL_TASKS) >= 10
    # every registered task has one now, so a name with no file stands in for "a task without one"
    missing = [t for t in TASKS if t not in MANUAL_TASKS] + ["no_such_task"]
    for task in missing:
        with pytest.raises(ValueError, match=f"no hand-written reward for task {task!r}"):
            manual_reward_source(task)


@pytest.mark.parametrize("task", MANUAL_TASKS)
def test_manual_reward_passes_the_gate_and_rises_stage_by_stage_along_the_expert_demos(task):
    program = _program(task, "manual")       # RewardProgramError if the gate rejects it
    assert program.source == manual_reward_source(task) and program.backend == "manual"
    demos = expert_demos(task)
    for demo, (reward, stages) in zip(demos, label_episodes(list(demos), program, RecognizeConfig())):
        assert demo.succeeded
        assert reward[-1] > reward[0] + 1.0
        # the mean reward of the steps at each stage level the expert went through rises with the level
        levels = [k for k in range(len(task_spec(task).stages) + 1) if (stages == k).any()]
        means = [float(reward[stages == k].mean()) for k in levels]
        assert len(levels) == len(task_spec(task).stages) + 1, levels
        assert all(b > a for a, b in zip(means, means[1:])), dict(zip(levels, means))
        # MV-MWM-sized: about one per stage, not the compiler's 5-per-stage bonus
        assert reward.max() <= len(task_spec(task).stages) + 2.0


@pytest.mark.parametrize("task", TASKS)
def test_sparse_reward_is_one_exactly_where_the_simulator_says_success(task):
    program = _program(task, "sparse")
    demos = expert_demos(task)
    for demo, (reward, _) in zip(demos, label_episodes(list(demos), program, RecognizeConfig())):
        assert set(np.unique(reward)) <= {0.0, 1.0}
        np.testing.assert_array_equal(reward == 1.0, demo.success.astype(bool))


@pytest.mark.parametrize("task", ["phone_on_base", "take_shoes_out_of_box", "empty_container"])
def test_stepwise_reward_is_the_staged_one_minus_its_bonuses_on_the_same_states(task):
    cfg = RecognizeConfig()
    staged, stepwise = _program(task, "staged"), _program(task, "stepwise")
    assert stepwise.source != staged.source
    bonus = stage_bonus_of(staged.source)
    assert bonus == cfg.stage_bonus
    demos = list(expert_demos(task))
    for (r_staged, s_staged), (r_step, s_step) in zip(label_episodes(demos, staged, cfg),
                                                      label_episodes(demos, stepwise, cfg)):
        np.testing.assert_array_equal(s_step, s_staged)
        assert (s_staged > 0).any()          # bonuses were there to drop
        np.testing.assert_allclose(r_step, r_staged - bonus * s_staged, atol=1e-5)
        assert r_step.max() <= 1.0 + 1e-6    # the compiler's stepwise reward lies in [0, 1]


def test_stepwise_refuses_a_program_whose_bonus_has_no_name():
    inline = "def reward(state):\n    done = state.flag('on.phone.base')\n    return (5.0 if done else 0.0), int(done)\n"
    with pytest.raises(ValueError, match="STAGE_BONUS"):
        without_stage_bonus(inline)


def test_an_unknown_variant_is_refused_naming_the_field():
    with pytest.raises(ValueError, match="reward_variant"):
        dataclasses.replace(RecognizeConfig(), reward_variant="shaped").validate()


def test_the_results_table_names_a_runs_reward_from_its_program_file(tmp_path):
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.recognize.compiler import compile_reward_program
    from robohorizon_nodes.recognize.hand_rewards import manual_reward_source, sparse_reward_source
    from robohorizon_nodes.sim.tasks import make_task
    from robohorizon_nodes.results.run_dirs import reward_source

    spec = make_task("phone_on_base").spec
    cases = {"manual": manual_reward_source("phone_on_base"), "sparse": sparse_reward_source(spec),
             "compiler": compile_reward_program(spec, load_section("recognize"))}
    labels = {}
    for name, source in cases.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "reward_program.py").write_text(source)
        labels[name] = reward_source(tmp_path / name / "reward_program.py", "phone_on_base", None)["label"]
    assert labels == {"manual": "hand-written (config/rewards/manual/phone_on_base.py)",
                      "sparse": "sparse (success only)", "compiler": "offline plan compiler"}
    (tmp_path / "edited").mkdir()                         # one character off: not called hand-written
    (tmp_path / "edited" / "reward_program.py").write_text(cases["manual"] + "\n")
    assert reward_source(tmp_path / "edited" / "reward_program.py", "phone_on_base", None)["label"] == "unknown unknown"
