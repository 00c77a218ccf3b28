"""results/curves.py + `robohorizon curves`: training-episode curves from both kinds of run directory."""

from __future__ import annotations

import json

import numpy as np
import pytest

from robohorizon_nodes.cli.main import main
from robohorizon_nodes.results.curves import episode_curve

ACTOR = "[INFO] [{t:.6f}] [robohorizon.pair{p}.actor_node]: episode {i}: {n} steps, return {r}, success {s}, " \
        "policy version 3, spool 0"


def graph_run(tmp_path):
    logs = tmp_path / "graph" / "logs"
    logs.mkdir(parents=True)
    (logs / "learner.log").write_text("[INFO] [1000.000000] [robohorizon.learner_node]: learner_node ready\n")
    (logs / "actor_0.log").write_text("\n".join([ACTOR.format(t=1010.0, p=0, i=0, n=200, r=5.5, s=False),
                                                 "[WARN] [1011.0] [x]: unrelated line",
                                                 ACTOR.format(t=1030.0, p=0, i=1, n=150, r=40.0, s=True)]) + "\n")
    (logs / "actor_1.log").write_text(ACTOR.format(t=1020.0, p=1, i=0, n=100, r=7.0, s=False) + "\n")
    return tmp_path / "graph"


def test_graph_episodes_from_every_actor_in_time_order_with_cumulative_steps(tmp_path):
    c = episode_curve(graph_run(tmp_path))
    assert c.kind == "graph" and len(c) == 3
    np.testing.assert_array_equal(c.env_steps, [200, 300, 450])     # actor 1's episode ended between actor 0's
    np.testing.assert_allclose(c.wall_s, [10.0, 20.0, 30.0])        # from the learner's first line
    np.testing.assert_allclose(c.returns, [5.5, 7.0, 40.0])
    assert c.success.tolist() == [False, False, True]
    ret, suc = c.smoothed(window=2)
    np.testing.assert_allclose(ret, [5.5, 6.25, 23.5])
    np.testing.assert_allclose(suc, [0.0, 0.0, 0.5])


def test_in_process_episodes_and_a_torn_last_line(tmp_path):
    run = tmp_path / "inproc"
    run.mkdir()
    recs = [{"kind": "progress", "env_steps": 10}, {"kind": "episode", "env_steps": 200, "wall_s": 60.0,
            "return": 3.0, "success": 0.0}, {"kind": "episode", "env_steps": 380, "wall_s": 90.0, "return": 9.0,
            "success": 1.0}]
    (run / "metrics.jsonl").write_text("\n".join(json.dumps(r) for r in recs) + '\n{"kind": "epis')
    c = episode_curve(run, "mine")
    assert (c.label, c.kind, c.env_steps.tolist(), c.success.tolist()) == ("mine", "in_process", [200, 380],
                                                                           [False, True])


def test_cli_writes_the_png_and_refuses_a_dir_that_is_no_run(tmp_path, capsys):
    out = tmp_path / "c.png"
    assert main(["curves", f"g={graph_run(tmp_path)}", "--out", str(out)]) == 0
    assert out.stat().st_size > 10_000 and "g (graph): 3 episodes, 450 env steps" in capsys.readouterr().out
    assert main(["curves", str(tmp_path / "nothing"), "--out", str(out)]) == 2
    assert "neither metrics.jsonl" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["curves", "--out", str(out)])


def test_a_demo_only_run_draws_its_empty_curve_without_a_legend_warning(tmp_path, recwarn):
    run = tmp_path / "demo_only"
    run.mkdir()
    (run / "metrics.jsonl").write_text(json.dumps({"kind": "progress", "env_steps": 0}) + "\n")
    out = tmp_path / "c.png"
    assert main(["curves", str(run), "--out", str(out)]) == 0
    assert out.exists()
    assert not [w for w in recwarn if "legend" in str(w.message)], [str(w.message) for w in recwarn]
