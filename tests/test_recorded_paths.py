"""Result files name runs relative to the repository, so a committed result means the same run on any checkout."""

from __future__ import annotations

import json

from robohorizon_nodes.results import recorded_paths
from robohorizon_nodes.results.recorded_paths import from_record, to_record
from robohorizon_nodes.results.results_table import load_results
from robohorizon_nodes.results.run_eval import RESULT_FORMAT, run_tag, save_result


def test_paths_inside_the_repository_are_recorded_relative_and_read_back_against_it(tmp_path):
    root = tmp_path / "checkout"
    (root / "runs" / "pob").mkdir(parents=True)
    assert to_record(root / "runs" / "pob", root=root) == "runs/pob"
    assert from_record("runs/pob", root=root) == root / "runs" / "pob"
    outside = tmp_path / "elsewhere" / "run"
    assert to_record(outside, root=root) == str(outside)                 # nothing better to say: absolute
    assert from_record(str(outside), root=root) == outside
    assert to_record(None) is None


def test_the_default_root_is_the_repository_this_code_lives_in():
    assert (recorded_paths.REPO_ROOT / "robohorizon_nodes" / "results" / "recorded_paths.py").is_file()
    assert to_record(recorded_paths.REPO_ROOT / "runs" / "x") == "runs/x"


def _record(run_dir: str, success: float, at: str) -> dict:
    return {"format": RESULT_FORMAT, "run_dir": run_dir, "run_name": "seed0", "kind": "in-process",
            "task": "phone_on_base", "agent": "robohorizon", "preset": "cpu", "training_seed": 0, "evaluated_at": at,
            "budget": {"env_steps": 1, "updates": 1, "wall_s": 1.0}, "reward_source": {"label": "x"},
            "success_ci95": [0.0, 1.0], "eval": {"episodes": 50, "success_rate": success, "max_stage_mean": 0.0}}


def test_one_run_recorded_absolute_before_and_relative_now_counts_once(tmp_path):
    absolute = str(recorded_paths.REPO_ROOT / "runs" / "grid" / "seed0")
    (tmp_path / "old.json").write_text(json.dumps(_record(absolute, 0.5, "2026-12-15T01:00:00+00:00")))
    (tmp_path / "new.json").write_text(json.dumps(_record("runs/grid/seed0", 0.1, "2026-12-21T01:00:00+00:00")))
    records = load_results(tmp_path)
    assert len(records) == 1 and records[0]["eval"]["success_rate"] == 0.1   # the later evaluation counts


def test_the_result_file_name_does_not_depend_on_how_the_run_dir_was_recorded(tmp_path):
    absolute = recorded_paths.REPO_ROOT / "runs" / "grid" / "seed0"
    a = save_result(_record(str(absolute), 0.5, "t"), tmp_path / "a")
    b = save_result(_record("runs/grid/seed0", 0.5, "t"), tmp_path / "b")
    assert a.name == b.name and run_tag(absolute) in a.name
