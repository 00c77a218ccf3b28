"""`robohorizon sweep`'s grid runner: one directory per (task, agent, seed), finished runs skipped, crashed ones
resumed, the wall-clock budget stops a run by SIGINT and counts it finished, evaluations written as they land.
The trainer is a stand-in script here (the real one is tested in test_train_loop / test_agent_variants)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from robohorizon_nodes.results.sweep import Sweep, plan_grid

# Writes run.json, then: exit with the code in CODE_FILE (default 0), or wait for SIGINT and exit 130 ("sleep").
FAKE_TRAIN = r'''
import json, os, signal, sys, time
from pathlib import Path
signal.signal(signal.SIGINT, lambda *a: sys.exit(130))     # as the trainer: SIGINT -> checkpoint, exit 130
run, code_file = Path(sys.argv[1]), Path(sys.argv[2])
assert not run.exists() or (run / "run.json").is_file() or "--resume" in sys.argv, "robohorizon train: not empty"
run.mkdir(parents=True, exist_ok=True)
(run / "run.json").write_text(json.dumps({"argv": sys.argv[3:]}))
(run / "checkpoint").mkdir(exist_ok=True)
(run / "checkpoint" / "learner.pt").write_text("stand-in")
(run / "pid.txt").write_text(f"{os.getpid()} {os.getsid(0)}")
with open(run / "starts.txt", "a") as f:
    f.write(" ".join(sys.argv[3:]) + "\n")
code = code_file.read_text().strip() if code_file.is_file() else "0"
t0 = time.time()
if code == "sleep":
    time.sleep(60)
if code == "stubborn":                   # ignores SIGINT: only SIGKILL ends it
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    time.sleep(60)
if code.startswith("short"):             # "short 1.5": run 1.5 s (0.1 s with RUN/fast), then finish
    time.sleep(0.1 if (run / "fast").is_file() or Path(f"{run}.fast").is_file() else float(code.split()[1]))
    code = "0"
(run / "domain.txt").write_text(f"{os.environ['ROS_DOMAIN_ID']} {t0} {time.time()}")
sys.exit(int(code))
'''


class FakeTrainerSweep(Sweep):
    def __init__(self, *args, code_file: Path, **kwargs):
        super().__init__(*args, **kwargs)
        self.code_file = code_file

    def train_argv(self, point):
        real = super().train_argv(point)          # what the real sweep would run, kept for the assertions
        return [sys.executable, "-c", FAKE_TRAIN, str(point.run_dir), str(self.code_file), *real[3:]]


def _starts(point) -> list[str]:
    path = point.run_dir / "starts.txt"
    return path.read_text().splitlines() if path.is_file() else []


def test_grid_has_one_directory_per_task_agent_seed_seed_major(tmp_path):
    grid = plan_grid(["robohorizon", "mv_mwm"], ["phone_on_base", "stack_wine"], 2, tmp_path)
    assert len(grid) == 8 and len({p.run_dir for p in grid}) == 8
    assert [p.seed for p in grid] == [0] * 4 + [1] * 4
    assert grid[0].run_dir == tmp_path / "phone_on_base" / "robohorizon" / "seed0"


def test_sweep_skips_finished_runs_resumes_crashed_ones_and_reuses_the_first_seeds_demos(tmp_path):
    grid = plan_grid(["mv_mwm"], ["phone_on_base"], 2, tmp_path / "runs")
    code = tmp_path / "code"
    sweep = FakeTrainerSweep(grid, preset="tiny", results_dir=tmp_path / "res", code_file=code, printer=lambda _: None)
    code.write_text("1")                              # every run crashes
    sweep.train_all()
    assert all(p.marker() is None for p in grid) and len(sweep.pending()) == 2
    (grid[0].run_dir / "demos" / "meta").mkdir(parents=True)
    (grid[0].run_dir / "demos" / "meta" / "info.json").write_text("{}")
    code.write_text("0")
    sweep.train_all()                                 # both resumed, now finished
    for point in grid:
        first, second = _starts(point)
        assert "--resume" not in first and second.endswith("--resume")
        assert "--agent-config mv_mwm" in second and f"seed={point.seed}" in second and "--in-process" in second
        assert point.marker()["status"] == "done"
    assert f"--demos {grid[0].run_dir / 'demos'}" in _starts(grid[1])[1]
    sweep.train_all()                                 # nothing left to do: no new start
    assert [len(_starts(p)) for p in grid] == [2, 2]


def test_the_budget_stops_a_run_by_sigint_and_counts_it_finished(tmp_path):
    grid = plan_grid(["robohorizon"], ["phone_on_base"], 1, tmp_path / "runs")
    code = tmp_path / "code"
    code.write_text("sleep")
    sweep = FakeTrainerSweep(grid, budget_minutes=6 / 60, results_dir=tmp_path / "res", code_file=code,
                             printer=lambda _: None)
    sweep.train_all()
    assert grid[0].marker()["status"] == "budget" and grid[0].marker()["budget_minutes"] == 6 / 60
    assert 6 <= grid[0].marker()["wall_s"] < 30          # the whole run: up to the SIGINT and its exit


def test_evaluations_are_written_per_run_and_not_repeated(tmp_path):
    grid = plan_grid(["robohorizon", "mv_mwm"], ["phone_on_base"], 1, tmp_path / "runs")
    code = tmp_path / "code"
    sweep = FakeTrainerSweep(grid, results_dir=tmp_path / "res", code_file=code, printer=lambda _: None)
    sweep.train_all()
    calls = []

    def evaluate(run_dir, episodes, seed_base, agent):
        calls.append((Path(run_dir).name, episodes, seed_base, agent))
        return {"run_dir": str(run_dir), "agent": agent, "eval": {"success_rate": 0.25}}

    written = sweep.evaluate_all(evaluate, episodes=7, seed_base=20_000)
    assert sorted(p.name for p in written) == ["phone_on_base__mv_mwm__seed0.json",
                                               "phone_on_base__robohorizon__seed0.json"]
    assert json.loads(written[0].read_text())["eval"]["success_rate"] == 0.25
    assert sorted(calls) == [("seed0", 7, 20_000, "mv_mwm"), ("seed0", 7, 20_000, "robohorizon")]
    assert sweep.evaluate_all(evaluate, episodes=7, seed_base=20_000) == [] and len(calls) == 2


FAKE_DEMOS = r'''
import json, sys
from pathlib import Path
out = Path(sys.argv[1]); (out / "meta").mkdir(parents=True); (out / "meta" / "info.json").write_text("{}")
(out / "demos.mcap").write_text("big"); (out / "labels").write_text("none")
'''

FAKE_EVAL = r'''
import json, sys
from pathlib import Path
run_dir, agent, episodes, seed_base, out = sys.argv[1:]
with open(Path(run_dir) / "evals.txt", "a") as f:
    f.write(f"{episodes} {seed_base}\n")
Path(out).parent.mkdir(parents=True, exist_ok=True)
Path(out).write_text(json.dumps({"run_dir": run_dir, "agent": agent, "eval": {"success_rate": 0.5}}))
'''


class FakeEverythingSweep(FakeTrainerSweep):
    def demos_argv(self, task):
        with open(self.code_file.parent / "demo_starts.txt", "a") as f:
            f.write(task + "\n")
        return [sys.executable, "-c", FAKE_DEMOS, str(self.task_demos(task))]

    def eval_argv(self, point):
        real = super().eval_argv(point)
        return [sys.executable, "-c", FAKE_EVAL, *real[3:]]


def test_shared_demos_are_made_once_per_task_and_every_run_is_evaluated_in_its_slot(tmp_path):
    grid = plan_grid(["robohorizon", "mv_mwm"], ["phone_on_base", "stack_wine"], 1, tmp_path / "runs")
    code = tmp_path / "code"
    sweep = FakeEverythingSweep(grid, results_dir=tmp_path / "res", code_file=code, printer=lambda _: None,
                                demos=7, eval_episodes=3, eval_seed_base=20_000, parallel=2)
    (tmp_path / "runs" / "stack_wine" / "demos").mkdir(parents=True)     # a demo run that died: made again
    sweep.train_all()
    assert sorted((tmp_path / "demo_starts.txt").read_text().split()) == ["phone_on_base", "stack_wine"]
    for point in grid:
        assert "--demos" not in _starts(point)[0] and _starts(point)[0].endswith("--resume")
        assert (point.run_dir / "demos" / "meta" / "info.json").is_file()      # its own copy, without the MCAP
        assert not (point.run_dir / "demos" / "demos.mcap").exists()
    (grid[0].run_dir / "demos" / "labels").write_text("robohorizon's")       # labelled in place by one agent...
    assert (grid[1].run_dir / "demos" / "labels").read_text() == "none"      # ...not the other's
    for point in grid:
        assert (point.run_dir / "evals.txt").read_text().split() == ["3", "20000"]
        result = json.loads((tmp_path / "res" / f"{point.name}.json").read_text())
        assert result["agent"] == point.agent and result["eval"]["success_rate"] == 0.5
    sweep.train_all()                                  # all finished and evaluated: nothing runs again
    assert sorted((tmp_path / "demo_starts.txt").read_text().split()) == ["phone_on_base", "stack_wine"]
    assert all(len(_starts(p)) == 1 and len((p.run_dir / "evals.txt").read_text().split()) == 2 for p in grid)
    (tmp_path / "res" / f"{grid[0].name}.json").unlink()   # a result lost: only that run is evaluated again
    sweep.train_all()
    assert len((grid[0].run_dir / "evals.txt").read_text().split()) == 4
    assert len((grid[1].run_dir / "evals.txt").read_text().split()) == 2


def test_graph_sweeps_train_graphs_and_graphs_running_at_once_never_share_a_ros_domain(tmp_path):
    grid = plan_grid(["robohorizon", "mv_mwm", "robohorizon_wo_key"], ["phone_on_base", "stack_wine"], 1,
                     tmp_path / "runs")
    code = tmp_path / "code"
    code.write_text("short 1.5")
    sweep = FakeTrainerSweep(grid, results_dir=tmp_path / "res", code_file=code, printer=lambda _: None,
                             parallel=2, mode="graph", actors=2, domain_base=190)
    for point in grid[1:5:2]:                    # two runs that end fast: the slots free up out of order
        point.run_dir.mkdir(parents=True)
        (point.run_dir / "run.json").write_text("{}")
        (point.run_dir / "fast").write_text("")
    sweep.train_all()
    spans = []
    for point in grid:
        argv = _starts(point)[-1]
        assert "--in-process" not in argv and "--actors 2" in argv
        domain, t0, t1 = (point.run_dir / "domain.txt").read_text().split()
        spans.append((int(domain), float(t0), float(t1)))
        assert point.marker()["mode"] == "graph"
    assert {d for d, _, _ in spans} <= {190, 191}
    for i, (d1, a1, b1) in enumerate(spans):
        for d2, a2, b2 in spans[i + 1:]:
            if a1 < b2 and a2 < b1:              # ran at the same time
                assert d1 != d2, spans
    with __import__("pytest").raises(ValueError, match="mode"):
        Sweep(grid, mode="ros")


def test_a_finished_run_is_kept_under_new_settings_unless_extend_reopens_it(tmp_path):
    grid = plan_grid(["robohorizon"], ["phone_on_base"], 1, tmp_path / "runs")
    code, lines = tmp_path / "code", []

    def sweep(steps, extend=False):
        return FakeEverythingSweep(grid, results_dir=tmp_path / "res", code_file=code, printer=lines.append,
                                   eval_episodes=2, extra_train_args=("--set", f"steps={steps}"), extend=extend)

    sweep(10).train_all()
    assert _starts(grid[0])[0].endswith("--set steps=10") and grid[0].marker()["train_args"] == ["--set", "steps=10"]
    sweep(20).train_all()                                   # other settings: named, not retrained
    assert len(_starts(grid[0])) == 1 and any("finished with other settings" in line for line in lines)
    sweep(20, extend=True).train_all()                      # reopened: resumed with the new budget, evaluated again
    assert _starts(grid[0])[1].endswith("--set steps=20 --resume")
    assert grid[0].marker()["train_args"] == ["--set", "steps=20"]
    assert len((grid[0].run_dir / "evals.txt").read_text().split()) == 4
    sweep(20, extend=True).train_all()                      # same settings now: nothing to do
    assert len(_starts(grid[0])) == 2


def _alive(pid: int) -> bool:
    """Running (a zombie, exited but not yet reaped, counts as ended)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (FileNotFoundError, IndexError):
        return False


def _pid(point) -> int:
    return int((point.run_dir / "pid.txt").read_text().split()[0])


def test_stop_now_interrupts_the_running_trainers_starts_nothing_and_the_next_sweep_resumes_them(tmp_path):
    grid = plan_grid(["robohorizon"], ["phone_on_base"], 3, tmp_path / "runs")
    code = tmp_path / "code"
    code.write_text("sleep")                      # each run waits for SIGINT (-> checkpoint, exit 130)
    lines = []
    sweep = FakeTrainerSweep(grid, parallel=2, results_dir=tmp_path / "res", code_file=code, printer=lines.append)
    threading.Timer(2.0, sweep.request_stop).start()
    t0 = time.monotonic()
    sweep.train_all()
    assert time.monotonic() - t0 < 20
    assert [len(_starts(p)) for p in grid] == [1, 1, 0]         # the third never started
    assert all(p.marker() is None for p in grid)                 # interrupted is not finished
    assert any("stopping: SIGINT to 2 trainer(s)" in line for line in lines), lines
    assert not any(_alive(_pid(p)) for p in grid[:2])
    code.write_text("0")
    FakeTrainerSweep(grid, parallel=2, results_dir=tmp_path / "res", code_file=code,
                     printer=lambda _: None).train_all()
    assert [p.marker()["status"] for p in grid] == ["done"] * 3
    assert all(_starts(p)[-1].endswith("--resume") for p in grid[:2])


def test_drain_lets_the_running_runs_finish_and_be_evaluated_and_starts_no_new_run(tmp_path):
    grid = plan_grid(["robohorizon"], ["phone_on_base"], 3, tmp_path / "runs")
    code = tmp_path / "code"
    code.write_text("short 3")
    grid[0].run_dir.parent.mkdir(parents=True)
    Path(f"{grid[0].run_dir}.fast").write_text("")    # seed0 ends (and is evaluated) while seed1 still runs
    evaluated = []

    class EvalSweep(FakeTrainerSweep):
        def _start(self, point, slot):
            started = super()._start(point, slot)
            if point.seed == 1:
                self.request_stop(drain=True)      # as `kill -USR1` right after the second run started
            return started

        def eval_argv(self, point):
            evaluated.append(point.name)
            return [sys.executable, "-c", "import sys, json; open(sys.argv[1], 'w').write(json.dumps("
                    "{'eval': {'success_rate': 0.5}}))", str(self.result_path(point))]

    (tmp_path / "res").mkdir()
    lines = []
    sweep = EvalSweep(grid, parallel=2, results_dir=tmp_path / "res", code_file=code, printer=lines.append,
                      eval_episodes=3)
    sweep.train_all()
    assert [p.marker() is not None for p in grid] == [True, True, False]
    assert _starts(grid[2]) == [] and sorted(evaluated) == sorted(p.name for p in grid[:2])
    assert sum("[sweep] draining: 2 running job(s)" in line for line in lines) == 1, lines


def test_a_trainer_that_ignores_sigint_is_killed_after_the_grace_time(tmp_path):
    grid = plan_grid(["robohorizon"], ["phone_on_base"], 1, tmp_path / "runs")
    code = tmp_path / "code"
    code.write_text("stubborn")
    sweep = FakeTrainerSweep(grid, results_dir=tmp_path / "res", code_file=code, printer=lambda _: None,
                             stop_grace_s=1.0)
    threading.Timer(1.5, sweep.request_stop).start()
    t0 = time.monotonic()
    sweep.train_all()
    assert time.monotonic() - t0 < 15 and not _alive(_pid(grid[0])) and grid[0].marker() is None


SWEEP_PROCESS = r"""
import sys
sys.path.insert(0, sys.argv[1])
from pathlib import Path
from test_sweep import FakeTrainerSweep
from robohorizon_nodes.results.sweep import install_stop_handlers, plan_grid
root = Path(sys.argv[2])
sweep = FakeTrainerSweep(plan_grid(["robohorizon"], ["phone_on_base"], 3, root / "runs"), parallel=2,
                         results_dir=root / "res", code_file=root / "code", printer=print)
install_stop_handlers(sweep)
sweep.train_all()
sys.exit(130 if sweep.stopping else 0)
"""


def test_sigterm_to_the_sweep_process_ends_its_trainers_instead_of_orphaning_them(tmp_path):
    """`kill <sweep pid>` (a nohup'd sweep, a job scheduler): before, the sweep died and its trainers ran on."""
    (tmp_path / "code").write_text("sleep")
    grid = plan_grid(["robohorizon"], ["phone_on_base"], 3, tmp_path / "runs")
    proc = subprocess.Popen([sys.executable, "-c", SWEEP_PROCESS, str(Path(__file__).parent), str(tmp_path)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    pids = []
    try:
        deadline = time.monotonic() + 30
        while not all((p.run_dir / "pid.txt").is_file() for p in grid[:2]) and time.monotonic() < deadline:
            time.sleep(0.2)
        pids = [_pid(p) for p in grid[:2]]
        for p in grid[:2]:
            pid, sid = map(int, (p.run_dir / "pid.txt").read_text().split())
            assert sid == pid               # its own session: a terminal's Ctrl-C reaches only the sweep
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=30)
        assert proc.returncode == 130, out
        assert "stopping: SIGINT to 2 trainer(s)" in out
        assert not any(_alive(pid) for pid in pids), out
    finally:
        for pid in pids:                    # ours: the stand-in trainers this test's sweep started
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
