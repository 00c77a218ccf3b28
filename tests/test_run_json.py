"""train/run_json.py: a resumed start that changes a run's settings moves run.json's top level to them and keeps
the old values, with the counters it resumed from; one that changes nothing leaves the file alone."""

from __future__ import annotations

import json

from robohorizon_nodes.train.run_json import changes, describe, record_resume

SAVED = {"task": "stack_wine", "agent": "dreamer", "preset": "cpu", "mae": "runs/w/kmv_mae", "demos": "runs/w/demos",
         "mode": "in-process", "config": {"steps": 0, "seed": 0, "policy_views": ["front", "wrist"]},
         "agent_config": {"name": "robohorizon", "overrides": {"agent": {"bc_scale": 1000}}},
         "reward_variant": "staged"}


def _current(**config):
    cur = json.loads(json.dumps(SAVED))
    cur["config"].update(config)
    cur["agent_config"]["overrides"]["agent"].update(bc_scale=10, actor_lr=1e-5)
    return cur


def test_changes_name_every_differing_leaf_old_and_new():
    got = changes(SAVED, _current(steps=8000))
    assert got == {"config.steps": [0, 8000], "agent_config.overrides.agent.bc_scale": [1000, 10],
                   "agent_config.overrides.agent.actor_lr": [None, 1e-5]}
    assert changes(SAVED, json.loads(json.dumps(SAVED))) == {}
    assert changes(SAVED, dict(SAVED, config=dict(SAVED["config"], policy_views=["front"]))) == {
        "config.policy_views": [["front", "wrist"], ["front"]]}


def test_a_changed_resume_moves_the_top_level_and_keeps_the_history(tmp_path):
    (tmp_path / "run.json").write_text(json.dumps(SAVED))
    first = record_resume(tmp_path, SAVED, _current(steps=8000), {"env_steps": 0, "updates": 2500})
    assert first["config.steps"] == [0, 8000]
    run = json.loads((tmp_path / "run.json").read_text())
    assert run["config"]["steps"] == 8000 and run["agent_config"]["overrides"]["agent"]["bc_scale"] == 10
    assert run["task"] == "stack_wine" and run["mode"] == "in-process"
    assert run["resumes"] == [{"at": {"env_steps": 0, "updates": 2500}, "changed": first}]
    second = record_resume(tmp_path, run, _current(steps=16000), {"env_steps": 8000, "updates": 3000})
    assert second == {"config.steps": [8000, 16000]}
    run2 = json.loads((tmp_path / "run.json").read_text())
    assert [r["at"]["env_steps"] for r in run2["resumes"]] == [0, 8000] and run2["config"]["steps"] == 16000


def test_an_unchanged_resume_writes_nothing(tmp_path):
    (tmp_path / "run.json").write_text("as it was")
    assert record_resume(tmp_path, SAVED, json.loads(json.dumps(SAVED)), None) == {}
    assert (tmp_path / "run.json").read_text() == "as it was"


def test_describe_is_one_line_and_says_how_many_it_left_out():
    line = describe({f"config.k{i}": [i, i + 1] for i in range(8)}, limit=3)
    assert line == "config.k0 0 -> 1, config.k1 1 -> 2, config.k2 2 -> 3, and 5 more"
