"""The results table's grid: agents x tasks x training seeds, each run trained by `robohorizon train --in-process`
(or, with ``mode="graph"``, by the supervised actor/learner graph) in its own directory, then evaluated; resumable at
every grid point. Graphs that run at the same time each get their own ROS domain (``domain_base`` + slot, a slot
being one of the ``parallel`` places a job runs in; the test suite keeps to domains 101-170).

    grid = plan_grid(["robohorizon", "mv_mwm"], ["phone_on_base", "stack_wine"], seeds=3, root=Path("runs/sweep"))
    sweep = Sweep(grid, preset="cpu", budget_minutes=30, parallel=1)
    sweep.run(evaluate=evaluate_run)         # train what is not finished, then evaluate what has no result yet

Layout: ``ROOT/<task>/<agent>/seed<k>/`` is one run (`robohorizon train`'s run directory; its log beside it,
``seed<k>.train.log``). With ``demos=N`` the
sweep first writes N scripted-expert demos per task into ``ROOT/<task>/demos`` (`robohorizon demos`, seeds 0..N-1)
and every run of that task starts from a copy of them in its own ``RUN/demos`` (without the MCAP): the same
expert trajectories for every agent, each copy labelled in place by that agent's own reward program (the KMV-MAE's
reward head and the replay's demo pool read those labels, so agents with different rewards cannot share a store). With ``demos=0`` the first seed of each
(task, agent) generates its own demos and later seeds reuse them. A run is finished when its ``sweep.json`` says so: ``done`` (the trainer's schedule ended)
or ``budget`` (``budget_minutes`` of wall time ran out: the trainer is sent SIGINT, checkpoints and exits 130, and
the checkpoint is what gets evaluated -- the budget is the table's stated budget; a budget that runs out before
the first learner checkpoint marks nothing). A run that crashed or was
interrupted otherwise has no ``sweep.json`` and is resumed (``--resume``) by the next sweep. With ``eval_episodes``
set, a finished run is evaluated in its slot right away (a `python -m robohorizon_nodes.results.sweep` subprocess, log seed<k>.eval.log:
`evaluate_run` on the held-out seeds), so both cores stay busy and each result lands as soon as its run ends, in
RESULTS/<task>__<agent>__seed<k>.json (atomically); a stopped sweep loses nothing.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

import torch

from robohorizon_nodes.data.atomic import atomic_write_text
from robohorizon_nodes.results.run_eval import evaluate_run
from robohorizon_nodes.train.loop import LEARNER_FILE

MARKER = "sweep.json"
GRAPH_LEARNER_FILE = "learner/learner.pt"   # learner_node's checkpoint in a graph run directory
INTERRUPTED = 130           # `robohorizon train`'s exit status after SIGINT (a resumable checkpoint is written)


@dataclasses.dataclass(frozen=True)
class GridPoint:
    agent: str
    task: str
    seed: int
    run_dir: Path

    @property
    def name(self) -> str:
        return f"{self.task}__{self.agent}__seed{self.seed}"

    def log(self, phase: str) -> Path:
        """The sweep's log of this run's ``phase`` ("train" or "eval"): ROOT/<task>/<agent>/seed<k>.<phase>.log."""
        return self.run_dir.parent / f"{self.run_dir.name}.{phase}.log"

    def marker(self) -> dict | None:
        path = self.run_dir / MARKER
        return json.loads(path.read_text()) if path.is_file() else None


def plan_grid(agents: list[str], tasks: list[str], seeds: int, root: Path) -> list[GridPoint]:
    """Every (agent, task, seed) in the order the sweep trains them: seed-major, so a stopped sweep has one seed
    of every cell before the second of any."""
    if seeds < 1 or not agents or not tasks:
        raise ValueError(f"need at least one agent, task and seed; got {agents}, {tasks}, seeds={seeds}")
    return [GridPoint(a, t, s, Path(root) / t / a / f"seed{s}") for s in range(seeds) for t in tasks for a in agents]


class Sweep:
    def __init__(self, grid: list[GridPoint], preset: str = "cpu", budget_minutes: float = 0.0, parallel: int = 1,
                 results_dir: Path = Path("benchmarks/results"), extra_train_args: tuple[str, ...] = (),
                 printer: Callable[[str], None] = print, domain_base: int = 180, demos: int = 0,
                 eval_episodes: int = 0, eval_seed_base: int = 10_000, mode: str = "in-process", actors: int = 1,
                 extend: bool = False, stop_grace_s: float = 300.0):
        if parallel < 1:
            raise ValueError(f"parallel must be >= 1, got {parallel}")
        if budget_minutes < 0:
            raise ValueError(f"budget_minutes must be >= 0 (0 = the preset's schedule), got {budget_minutes}")
        self.grid, self.preset, self.budget_s = grid, preset, 60.0 * budget_minutes
        self.parallel, self.results_dir, self.extra = parallel, Path(results_dir), tuple(extra_train_args)
        if mode not in ("in-process", "graph") or actors < 1:
            raise ValueError(f"mode must be 'in-process' or 'graph' and actors >= 1, got {mode!r}, {actors}")
        self.mode, self.actors, self.extend = mode, actors, extend
        if demos < 0 or eval_episodes < 0:
            raise ValueError(f"demos and eval_episodes must be >= 0, got {demos}, {eval_episodes}")
        self.say, self.domain_base = printer, domain_base
        self.demos, self.eval_episodes, self.eval_seed_base = demos, eval_episodes, eval_seed_base
        self.root = Path(grid[0].run_dir).parents[2] if grid else Path(".")
        self.stopping: str | None = None    # None, "drain" (start nothing new) or "now" (interrupt what runs)
        self.stop_grace_s = stop_grace_s    # after a "now" stop, jobs still running this long later get SIGKILL
        self._kill_now = False
        self._drain_said = False

    # ---- stopping -------------------------------------------------------------------------------------------------
    def request_stop(self, drain: bool = False) -> None:
        """Safe from a signal handler. ``drain``: no new run starts; the running ones end as they would (marked
        finished) and are evaluated, then ``train_all`` returns. Otherwise stop now: every running
        trainer gets SIGINT (it checkpoints and exits 130; the run is *not* marked finished and the next sweep
        resumes it), evaluations and demo jobs SIGTERM (they write their outputs atomically at their end, so nothing
        half-written stays); whatever still runs ``stop_grace_s`` later, or at a second stop-now, gets SIGKILL."""
        if drain:
            self.stopping = self.stopping or "drain"
        elif self.stopping == "now":
            self._kill_now = True
        else:
            self.stopping = "now"

    def _stop_jobs(self, jobs: list[tuple[subprocess.Popen, bool]], deadline: float | None) -> float | None:
        """Stop-now handling inside a wait loop: jobs = (process, is_trainer) still to end; returns the deadline
        (set at the first call) after which the survivors are killed."""
        if self.stopping != "now":
            return deadline
        jobs = [(proc, trainer) for proc, trainer in jobs if proc.poll() is None]
        if deadline is None:
            for proc, trainer in jobs:
                proc.send_signal(signal.SIGINT if trainer else signal.SIGTERM)
            self.say(f"[sweep] stopping: SIGINT to {sum(t for _, t in jobs)} trainer(s) (they checkpoint; the next "
                     f"sweep resumes them), SIGTERM to {sum(not t for _, t in jobs)} other job(s); SIGKILL in "
                     f"{self.stop_grace_s:.0f} s or at the next stop signal")
            deadline = time.monotonic() + self.stop_grace_s
        if self._kill_now or time.monotonic() >= deadline:
            for proc, _ in jobs:
                proc.kill()
                proc.wait()
                self.say(f"[sweep] killed pid {proc.pid} (it did not stop in time)")
        return deadline

    # ---- training ---------------------------------------------------------------------------------------------
    def train_argv(self, point: GridPoint) -> list[str]:
        """The `robohorizon train` command of one grid point (resumes a run directory that has a run in it)."""
        argv = [sys.executable, "-m", "robohorizon_nodes.cli.main", "train", "--task", point.task, "--preset",
                self.preset, *(["--in-process"] if self.mode == "in-process" else ["--actors", str(self.actors)]),
                "--agent-config", point.agent, "--out", str(point.run_dir), "--set", f"seed={point.seed}", *self.extra]
        first = self.grid_point(point.agent, point.task, 0)
        if self.demos:
            pass                                  # RUN/demos, the copy _start made: train's own demos path
        elif point.seed != 0 and first is not None and (first.run_dir / "demos" / "meta" / "info.json").is_file():
            argv += ["--demos", str(first.run_dir / "demos")]
        if (point.run_dir / "run.json").is_file() or (point.run_dir / "demos").is_dir():
            argv.append("--resume")               # (with only RUN/demos: "nothing to resume; starting fresh")
        return argv

    def task_demos(self, task: str) -> Path:
        """The demos every run of ``task`` shares (``demos`` > 0)."""
        return self.root / task / "demos"

    def demos_argv(self, task: str) -> list[str]:
        return [sys.executable, "-m", "robohorizon_nodes.cli.main", "demos", "--task", task, "--num",
                str(self.demos), "--out", str(self.task_demos(task)), "--seed", "0", "--no-progress"]

    def eval_argv(self, point: GridPoint) -> list[str]:
        """The in-slot evaluation of a finished run (this module's ``__main__``)."""
        return [sys.executable, "-m", "robohorizon_nodes.results.sweep", str(point.run_dir), point.agent,
                str(self.eval_episodes), str(self.eval_seed_base), str(self.result_path(point))]

    def result_path(self, point: GridPoint) -> Path:
        return self.results_dir / f"{point.name}.json"

    def make_demos(self) -> list[str]:
        """Write each task's shared demos (``parallel`` at a time); returns the tasks whose demos failed. A
        directory without meta/info.json is a demo run that did not finish: it is deleted and made again."""
        tasks = list(dict.fromkeys(p.task for p in self.grid)) if self.demos else []
        todo = [t for t in tasks if not (self.task_demos(t) / "meta" / "info.json").is_file()]
        running, failed = {}, []
        deadline = None
        while (todo and not self.stopping) or running:
            while todo and len(running) < self.parallel and not self.stopping:
                task = todo.pop(0)
                shutil.rmtree(self.task_demos(task), ignore_errors=True)
                self.task_demos(task).parent.mkdir(parents=True, exist_ok=True)
                log = open(self.task_demos(task).parent / "demos.log", "a")
                self.say(f"[sweep] demos {task}: {self.demos} expert demos -> {self.task_demos(task)}")
                running[task] = subprocess.Popen(["nice", "-n", "15", *self.demos_argv(task)], stdout=log,
                                                 stderr=subprocess.STDOUT, start_new_session=True)
            time.sleep(1.0)
            deadline = self._stop_jobs([(proc, False) for proc in running.values()], deadline)
            for task, proc in list(running.items()):
                if proc.poll() is not None:
                    del running[task]
                    if proc.returncode != 0:
                        failed.append(task)
                        self.say(f"[sweep] demos {task}: exit {proc.returncode}; see "
                                 f"{self.task_demos(task).parent / 'demos.log'}")
        return failed

    def grid_point(self, agent: str, task: str, seed: int) -> GridPoint | None:
        return next((p for p in self.grid if (p.agent, p.task, p.seed) == (agent, task, seed)), None)

    def pending(self) -> list[GridPoint]:
        return [p for p in self.grid if p.marker() is None]

    def train_all(self) -> None:
        """Train every unfinished grid point, ``parallel`` at a time, each under ``nice`` with its own log; with
        ``eval_episodes``, a run that finishes is evaluated next in its slot (unless its result is there)."""
        self._settings_changed()
        failed_demos = set(self.make_demos())
        if self.stopping:
            return
        todo = [p for p in self.pending() if p.task not in failed_demos]
        evals = [p for p in self.grid if self.eval_episodes and p.marker() is not None
                 and not self.result_path(p).is_file()]
        running: dict = {}
        self.say(f"[sweep] {len(self.grid)} runs, {len(self.grid) - len(self.pending())} finished, {len(todo)} to "
                 f"train ({'budget %.0f min each' % (self.budget_s / 60) if self.budget_s else 'the preset schedule'}"
                 f", {self.parallel} at a time)" + (f", {len(evals)} to evaluate" if evals else ""))
        deadline = None
        while (todo and not self.stopping) or (evals and self.stopping != "now") or running:
            while len(running) < self.parallel:
                slot = min(set(range(self.parallel)) - {job[2] for job in running.values()})   # a free one
                if evals and self.stopping != "now":          # draining still evaluates what finished
                    point = evals.pop(0)
                    running[(point, "eval")] = (*self._start_eval(point), slot, time.monotonic())
                elif todo and not self.stopping:
                    point = todo.pop(0)
                    running[(point, "train")] = (*self._start(point, slot), slot, time.monotonic())
                else:
                    break
            time.sleep(1.0)
            if self.stopping == "drain" and not self._drain_said:   # said here: a signal handler must not print
                self._drain_said = True
                self.say(f"[sweep] draining: {len(running)} running job(s) finish (finished runs are evaluated); "
                         f"{len(todo)} run(s) not started (the same command goes on with them)")
            deadline = self._stop_jobs([(job[0], phase == "train") for (_, phase), job in running.items()], deadline)
            for (point, phase), (proc, t0, slot, started) in list(running.items()):
                if phase == "train" and proc.poll() is None and self.budget_s and self.stopping != "now" and \
                        time.monotonic() - t0 >= self.budget_s:
                    proc.send_signal(signal.SIGINT)       # the trainer checkpoints and exits 130
                    running[(point, phase)] = (proc, float("inf"), slot, started)
                if proc.poll() is None:
                    continue
                del running[(point, phase)]
                if phase == "train":
                    self._finish(point, proc.returncode, t0, started)
                    if self.eval_episodes and point.marker() is not None and not self.result_path(point).is_file() \
                            and self.stopping != "now":
                        evals.insert(0, point)
                elif proc.returncode == 0 and self.result_path(point).is_file():
                    result = json.loads(self.result_path(point).read_text())
                    self.say(f"[sweep] evaluated {point.name}: success "
                             f"{100 * result['eval']['success_rate']:.0f}% -> {self.result_path(point)}")
                else:
                    self.say(f"[sweep] evaluating {point.name}: exit {proc.returncode}; see "
                             f"{point.log('eval')}")

    def _settings_changed(self) -> None:
        """A finished run whose recorded settings (``train_args``, wall budget) differ from this sweep's is kept and
        named, or with ``extend`` reopened: its marker and result go, the next start resumes it (--resume: a run
        with a larger ``steps`` trains on from its checkpoint; its demos and frozen encoder stay as they are)."""
        for point in self.grid:
            marker = point.marker()
            if marker is None or "train_args" not in marker:
                continue
            mine = {"train_args": list(self.extra), "budget_minutes": self.budget_s / 60}
            theirs = {k: marker.get(k) for k in mine}
            if theirs == mine:
                continue
            if self.extend:
                (point.run_dir / MARKER).unlink()
                self.result_path(point).unlink(missing_ok=True)
                self.say(f"[sweep] {point.name}: finished with {theirs}; extending it with {mine} (resumed)")
            else:
                self.say(f"[sweep] {point.name}: finished with other settings {theirs} (now {mine}); kept as it is "
                         f"(--extend trains it on with these)")

    def _copy_demos(self, point: GridPoint) -> None:
        target = point.run_dir / "demos"
        if (target / "meta" / "info.json").is_file():
            return
        shutil.rmtree(target, ignore_errors=True)
        partial = point.run_dir / "demos.copying"
        shutil.rmtree(partial, ignore_errors=True)
        point.run_dir.mkdir(parents=True, exist_ok=True)
        shutil.copytree(self.task_demos(point.task), partial, ignore=shutil.ignore_patterns("*.mcap"))
        partial.rename(target)

    def _start_eval(self, point: GridPoint):
        log = open(point.log("eval"), "a")
        self.say(f"[sweep] evaluate {point.name}: {self.eval_episodes} episodes from seed {self.eval_seed_base}")
        return subprocess.Popen(["nice", "-n", "15", *self.eval_argv(point)], stdout=log,
                                stderr=subprocess.STDOUT, start_new_session=True), time.monotonic()

    def _start(self, point: GridPoint, slot: int):
        point.run_dir.parent.mkdir(parents=True, exist_ok=True)
        if self.demos and not (point.run_dir / "run.json").is_file():
            self._copy_demos(point)
        log = open(point.log("train"), "a")     # beside the run: `robohorizon train` wants an empty new DIR
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain_base + slot))
        argv = ["nice", "-n", "15", *self.train_argv(point)]
        self.say(f"[sweep] train {point.name}: {' '.join(argv[3:])}")
        return subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=env,
                                start_new_session=True), time.monotonic()

    def _finish(self, point: GridPoint, code: int, t0: float, started: float) -> None:
        """``t0``: the start, or inf once the budget's SIGINT went out; ``started``: the start in any case."""
        budget_hit = t0 == float("inf")
        checkpoints = (point.run_dir / LEARNER_FILE, point.run_dir / GRAPH_LEARNER_FILE)
        if budget_hit and code == INTERRUPTED and not any(path.is_file() for path in checkpoints):
            self.say(f"[sweep] {point.name}: the budget ran out before the first learner checkpoint (still making "
                     f"demos or the encoder?): nothing to evaluate; give more --budget-minutes (resumed next time)")
        elif code == 0 or (budget_hit and code == INTERRUPTED):
            status = "done" if code == 0 else "budget"
            atomic_write_text(point.run_dir / MARKER, json.dumps(
                {"status": status, "agent": point.agent, "task": point.task, "seed": point.seed,
                 "budget_minutes": self.budget_s / 60, "preset": self.preset, "mode": self.mode,
                 "train_args": list(self.extra), "wall_s": round(time.monotonic() - started, 1)}, indent=1) + "\n")
            self.say(f"[sweep] {point.name}: {status}")
        else:
            self.say(f"[sweep] {point.name}: exit {code}; see {point.log('train')} (the next sweep resumes it)")

    # ---- evaluation -------------------------------------------------------------------------------------------
    def evaluate_all(self, evaluate: Callable[..., dict], episodes: int, seed_base: int) -> list[Path]:
        """``evaluate(run_dir, episodes, seed_base, agent=...)`` for every finished run without a result yet."""
        self.results_dir.mkdir(parents=True, exist_ok=True)
        written = []
        for point in self.grid:
            out = self.result_path(point)
            if point.marker() is None or out.is_file():
                continue
            result = evaluate(point.run_dir, episodes=episodes, seed_base=seed_base, agent=point.agent)
            atomic_write_text(out, json.dumps(result, indent=1) + "\n")
            self.say(f"[sweep] evaluated {point.name}: success {100 * result['eval']['success_rate']:.0f}% -> {out}")
            written.append(out)
        return written


def install_stop_handlers(sweep: Sweep) -> None:
    """SIGINT (Ctrl-C) and SIGTERM: ``sweep.request_stop()`` (a second one kills what still runs); SIGUSR1:
    ``request_stop(drain=True)``. The jobs run in their own sessions, so a terminal's Ctrl-C reaches the sweep only
    and each trainer gets exactly one SIGINT from it (a second SIGINT could cut a trainer's checkpoint short)."""
    signal.signal(signal.SIGINT, lambda *_: sweep.request_stop())
    signal.signal(signal.SIGTERM, lambda *_: sweep.request_stop())
    signal.signal(signal.SIGUSR1, lambda *_: sweep.request_stop(drain=True))


def _evaluate_main(argv: list[str]) -> int:
    """``python -m robohorizon_nodes.results.sweep RUN_DIR AGENT EPISODES SEED_BASE OUT``: one run's evaluation
    (the sweep's in-slot job), written to OUT atomically."""
    run_dir, agent, episodes, seed_base, out = argv
    torch.set_num_threads(1)
    result = evaluate_run(run_dir, episodes=int(episodes), seed_base=int(seed_base), agent=agent,
                          printer=lambda line: print(line, flush=True))
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(Path(out), json.dumps(result, indent=1) + "\n")
    print(f"success {100 * result['eval']['success_rate']:.0f}% -> {out}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(_evaluate_main(sys.argv[1:]))
