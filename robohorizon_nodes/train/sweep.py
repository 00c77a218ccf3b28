"""The results table's grid: agents x tasks x training seeds, each run trained by `robohorizon train --in-process`
in its own directory, then evaluated; resumable at every grid point.

    grid = plan_grid(["robohorizon", "mv_mwm"], ["phone_on_base", "stack_wine"], seeds=3, root=Path("runs/sweep"))
    sweep = Sweep(grid, preset="cpu", budget_minutes=30, parallel=1)
    sweep.run(evaluate=evaluate_run)         # train what is not finished, then evaluate what has no result yet

Layout: ``ROOT/<task>/<agent>/seed<k>/`` is one run (`robohorizon train`'s run directory); the first seed of each
(task, agent) generates the demos and later seeds reuse them (``--demos``; the same expert demos, labelled by that
agent's reward program). A run is finished when its ``sweep.json`` says so: ``done`` (the trainer's schedule ended)
or ``budget`` (``budget_minutes`` of wall time ran out: the trainer is sent SIGINT, checkpoints and exits 130, and
the checkpoint is what gets evaluated -- the budget is the table's stated budget; a budget that runs out before
the first learner checkpoint marks nothing). A run that crashed or was
interrupted otherwise has no ``sweep.json`` and is resumed (``--resume``) by the next sweep. Each evaluation is
written to RESULTS/<task>__<agent>__seed<k>.json atomically as soon as it lands, so a stopped sweep loses nothing.
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

from robohorizon_nodes.data.atomic import atomic_write_text
from robohorizon_nodes.train.loop import LEARNER_FILE

MARKER = "sweep.json"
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
                 printer: Callable[[str], None] = print, domain_base: int = 150):
        if parallel < 1:
            raise ValueError(f"parallel must be >= 1, got {parallel}")
        if budget_minutes < 0:
            raise ValueError(f"budget_minutes must be >= 0 (0 = the preset's schedule), got {budget_minutes}")
        self.grid, self.preset, self.budget_s = grid, preset, 60.0 * budget_minutes
        self.parallel, self.results_dir, self.extra = parallel, Path(results_dir), tuple(extra_train_args)
        self.say, self.domain_base = printer, domain_base

    # ---- training ---------------------------------------------------------------------------------------------
    def train_argv(self, point: GridPoint) -> list[str]:
        """The `robohorizon train` command of one grid point (resumes a run directory that has a run in it)."""
        argv = [sys.executable, "-m", "robohorizon_nodes.cli.main", "train", "--task", point.task, "--preset",
                self.preset, "--in-process", "--agent-config", point.agent, "--out", str(point.run_dir),
                "--set", f"seed={point.seed}", *self.extra]
        first = self.grid_point(point.agent, point.task, 0)
        if point.seed != 0 and first is not None and (first.run_dir / "demos" / "meta" / "info.json").is_file():
            argv += ["--demos", str(first.run_dir / "demos")]
        if (point.run_dir / "run.json").is_file():
            argv.append("--resume")
        return argv

    def grid_point(self, agent: str, task: str, seed: int) -> GridPoint | None:
        return next((p for p in self.grid if (p.agent, p.task, p.seed) == (agent, task, seed)), None)

    def pending(self) -> list[GridPoint]:
        return [p for p in self.grid if p.marker() is None]

    def train_all(self) -> None:
        """Train every unfinished grid point, ``parallel`` at a time, each under ``nice`` with its own log."""
        todo, running = self.pending(), {}
        self.say(f"[sweep] {len(self.grid)} runs, {len(self.grid) - len(todo)} finished, {len(todo)} to train "
                 f"({'budget %.0f min each' % (self.budget_s / 60) if self.budget_s else 'the preset schedule'}, "
                 f"{self.parallel} at a time)")
        slot = 0
        while todo or running:
            while todo and len(running) < self.parallel:
                point = todo.pop(0)
                running[point] = self._start(point, slot % self.parallel)
                slot += 1
            time.sleep(1.0)
            for point, (proc, t0) in list(running.items()):
                if proc.poll() is None and self.budget_s and time.monotonic() - t0 >= self.budget_s:
                    proc.send_signal(signal.SIGINT)       # the trainer checkpoints and exits 130
                    running[point] = (proc, float("inf"))
                if proc.poll() is not None:
                    del running[point]
                    self._finish(point, proc.returncode, t0)

    def _start(self, point: GridPoint, slot: int):
        point.run_dir.mkdir(parents=True, exist_ok=True)
        log = open(point.run_dir / "sweep.log", "a")
        env = dict(os.environ, ROS_DOMAIN_ID=str(self.domain_base + slot))
        argv = ["nice", "-n", "15", *self.train_argv(point)]
        self.say(f"[sweep] train {point.name}: {' '.join(argv[3:])}")
        return subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, env=env), time.monotonic()

    def _finish(self, point: GridPoint, code: int, t0: float) -> None:
        budget_hit = t0 == float("inf")
        if budget_hit and code == INTERRUPTED and not (point.run_dir / LEARNER_FILE).is_file():
            self.say(f"[sweep] {point.name}: the budget ran out before the first learner checkpoint (still making "
                     f"demos or the encoder?): nothing to evaluate; give more --budget-minutes (resumed next time)")
        elif code == 0 or (budget_hit and code == INTERRUPTED):
            status = "done" if code == 0 else "budget"
            atomic_write_text(point.run_dir / MARKER, json.dumps(
                {"status": status, "agent": point.agent, "task": point.task, "seed": point.seed,
                 "budget_minutes": self.budget_s / 60, "preset": self.preset}, indent=1) + "\n")
            self.say(f"[sweep] {point.name}: {status}")
        else:
            self.say(f"[sweep] {point.name}: exit {code}; see {point.run_dir / 'sweep.log'} (the next sweep resumes it)")

    # ---- evaluation -------------------------------------------------------------------------------------------
    def evaluate_all(self, evaluate: Callable[..., dict], episodes: int, seed_base: int) -> list[Path]:
        """``evaluate(run_dir, episodes, seed_base, agent=...)`` for every finished run without a result yet."""
        self.results_dir.mkdir(parents=True, exist_ok=True)
        written = []
        for point in self.grid:
            out = self.results_dir / f"{point.name}.json"
            if point.marker() is None or out.is_file():
                continue
            result = evaluate(point.run_dir, episodes=episodes, seed_base=seed_base, agent=point.agent)
            atomic_write_text(out, json.dumps(result, indent=1) + "\n")
            self.say(f"[sweep] evaluated {point.name}: success {100 * result['eval']['success_rate']:.0f}% -> {out}")
            written.append(out)
        return written
