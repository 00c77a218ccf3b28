"""benchmarks/paired_evals.py: the flips between two evaluations of the same seeds, the exact sign test on them,
and the inputs it reads (a run directory stands for its eval.json; anything else is refused by name)."""

from __future__ import annotations

import importlib.util
import json

import pytest

from tests.ros_harness import ROOT

_spec = importlib.util.spec_from_file_location("paired_evals", ROOT / "benchmarks" / "paired_evals.py")
paired_evals = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(paired_evals)


def _write_eval(path, successes: list[bool], seed_base: int = 10000, nested: bool = False):
    per = [{"seed": seed_base + i, "success": s} for i, s in enumerate(successes)]
    path.write_text(json.dumps({"eval": {"per_episode": per}} if nested else {"per_episode": per}))
    return path


def test_sign_test_matches_the_binomial_tail():
    assert paired_evals.sign_test(0, 0) == 1.0
    assert paired_evals.sign_test(5, 5) == 1.0
    # 13 lost / 4 gained: 2 * P(X <= 4 | n = 17, 1/2) = 2 * 3214 / 131072
    assert paired_evals.sign_test(13, 4) == pytest.approx(2 * 3214 / 2 ** 17)
    assert paired_evals.sign_test(4, 13) == paired_evals.sign_test(13, 4)
    assert paired_evals.sign_test(0, 10) == pytest.approx(2 / 2 ** 10)


def test_flips_count_each_direction_over_the_same_seeds(tmp_path):
    before = _write_eval(tmp_path / "a.json", [True, True, False, False, True])
    after = _write_eval(tmp_path / "b.json", [True, False, True, True, True], nested=True)
    r = paired_evals.compare(str(before), str(after))
    assert (r["n"], r["before_successes"], r["after_successes"], r["lost"], r["gained"]) == (5, 3, 4, 1, 2)


def test_a_run_directory_stands_for_its_eval_json(tmp_path):
    (tmp_path / "run_a").mkdir()
    (tmp_path / "run_b").mkdir()
    _write_eval(tmp_path / "run_a" / "eval.json", [True, False, False])
    _write_eval(tmp_path / "run_b" / "eval.json", [False, True, True])
    r = paired_evals.compare(str(tmp_path / "run_a"), str(tmp_path / "run_b"))
    assert (r["lost"], r["gained"]) == (1, 2)


def test_bad_inputs_are_refused_by_name(tmp_path):
    (tmp_path / "unevaluated").mkdir()
    with pytest.raises(SystemExit, match="unevaluated/eval.json: no such evaluation file"):
        paired_evals.outcomes(str(tmp_path / "unevaluated"))
    (tmp_path / "list.json").write_text("[1, 2]")
    with pytest.raises(SystemExit, match="list.json: no per_episode list"):
        paired_evals.outcomes(str(tmp_path / "list.json"))
    (tmp_path / "torn.json").write_text('{"per_episode": [')
    with pytest.raises(SystemExit, match="torn.json: not JSON"):
        paired_evals.outcomes(str(tmp_path / "torn.json"))
    a = _write_eval(tmp_path / "a.json", [True, False])
    b = _write_eval(tmp_path / "b.json", [True, False], seed_base=20000)
    with pytest.raises(SystemExit, match="not run on the same seeds"):
        paired_evals.compare(str(a), str(b))
