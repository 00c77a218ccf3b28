"""The results table (paper Table 1): success rates of evaluated runs, short-horizon tasks, long-horizon tasks and
their averages, one column per agent, each cell the mean ± std over training seeds with n.

    records = load_results("benchmarks/results")          # every per-run JSON `robohorizon eval` wrote there
    markdown = build_table(records)                       # -> TABLE.md's text
    write_table("benchmarks/results")                     # both, written atomically to benchmarks/results/TABLE.md

Short vs long: the paper's 4 short-horizon RLBench tasks (phone on base, take umbrella, put rubbish in bin, stack wine)
are exactly the sim registry's tasks with ``TaskSpec.horizon`` 2 (two stages: grasp, then place/lift); its 6 long
ones have 4-6 stages. So a task is short when its horizon is <= SHORT_HORIZON_MAX_STAGES, and a task added later
falls where its stage count puts it. The three furniture-assembly tasks (FURNITUREBENCH_TASKS: our PyBullet analogues
of FurnitureBench's, 7-11 stages) are long-horizon tasks with their own block, as in the paper, whose long average
is over its 9 long-horizon tasks (6 RLBench + 3 FurnitureBench). Layout: the paper lists models as rows and tasks as
columns; with 10+ task columns a Markdown table no longer reads, so rows here are tasks (grouped short, then long,
each group followed by its average) and columns are agents. A cell exists only where a JSON stands behind it; an
average says over how many of its group's tasks it was taken when some are missing, and std there is not shown (the
paper gives none for averages). std is the sample std (ddof 1) over training seeds; one seed shows no ± .
"""

from __future__ import annotations

import datetime
import json
import math
import re
import os
from pathlib import Path

from robohorizon_nodes.data.atomic import atomic_write_text
from robohorizon_nodes.results.recorded_paths import from_record
from robohorizon_nodes.sim.tasks import TASKS, make_task

SHORT_HORIZON_MAX_STAGES = 2
FURNITUREBENCH_TASKS = ("lamp", "round_table", "cabinet")   # the paper's FurnitureBench block (our sim analogues)
# Column order: the paper's RoboHorizon, its ablations and its baselines first, then any other label.
AGENT_ORDER = ("robohorizon", "robohorizon_wo_llm", "robohorizon_wo_key", "mv_mwm", "mwm", "tcn_wm", "mae_wm",
               "clip_wm", "dreamer", "bc")
RESULT_FORMATS = ("robohorizon-eval-run/1",)
# The paper's MAE+WM and CLIP+WM sit on frozen pre-trained weights that cannot be downloaded here: without a run of
# theirs (a local checkpoint: config/agents/<name>.yaml) their columns say so instead of holding numbers.
NEEDS_WEIGHTS = {"mae_wm": "MAE+WM", "clip_wm": "CLIP+WM"}
NEEDS_WEIGHTS_CELL = "needs weights"


def task_class(task: str) -> str:
    """"short" or "long" by the task's number of stages (module docstring)."""
    return "short" if make_task(task).spec.horizon <= SHORT_HORIZON_MAX_STAGES else "long"


def load_results(folder: str | os.PathLike) -> list[dict]:
    """Every per-run record in ``folder``'s *.json (a file of `eval --out` with several runs gives each of them).
    The same run evaluated twice: the later evaluation counts. ValueError for a JSON that is not a result."""
    records: dict[str, dict] = {}
    for path in sorted(Path(folder).glob("*.json")):
        try:
            data = json.loads(path.read_text())
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not JSON ({exc})") from exc
        runs = data.get("runs", [data]) if isinstance(data, dict) else None
        if not runs or any(not isinstance(r, dict) or r.get("format") not in RESULT_FORMATS for r in runs):
            raise ValueError(f"{path}: not a `robohorizon eval` result (format {RESULT_FORMATS[0]})")
        for r in runs:
            r = dict(r, json_file=path.name)
            key = str(from_record(r["run_dir"]))   # recorded relative or absolute: one run, one key
            if key not in records or r["evaluated_at"] >= records[key]["evaluated_at"]:
                records[key] = r
    return list(records.values())


def _agents(records: list[dict]) -> list[str]:
    seen = {r["agent"] for r in records}
    return [a for a in AGENT_ORDER if a in seen] + sorted(seen - set(AGENT_ORDER))


def _tasks() -> tuple[list[str], list[str]]:
    """(short tasks, long tasks): the long ones RLBench-style first, then the FurnitureBench block (registry order)."""
    short = [t for t in TASKS if task_class(t) == "short"]
    long = [t for t in TASKS if t not in short]
    return short, [t for t in long if t not in FURNITUREBENCH_TASKS] + [t for t in long if t in FURNITUREBENCH_TASKS]


def mean_std(values: list[float]) -> tuple[float, float | None]:
    """Mean and sample standard deviation (ddof 1; None for one value: one training seed has no spread)."""
    n = len(values)
    mean = sum(values) / n
    if n < 2:
        return mean, None
    return mean, math.sqrt(sum((v - mean) ** 2 for v in values) / (n - 1))


def cell_stats(records: list[dict]) -> dict[tuple[str, str], dict]:
    """(task, agent) -> {"mean", "std", "n", "episodes"} in percent, from the records behind that cell."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in records:
        groups.setdefault((r["task"], r["agent"]), []).append(r)
    out = {}
    for key, runs in groups.items():
        mean, std = mean_std([100.0 * r["eval"]["success_rate"] for r in runs])
        out[key] = {"mean": mean, "std": std, "n": len(runs), "episodes": sorted({r["eval"]["episodes"] for r in runs}),
                    "training_seeds": len({r["training_seed"] for r in runs})}
    return out


def format_cell(stats: dict | None) -> str:
    if stats is None:
        return ""
    spread = f" ± {stats['std']:.1f}" if stats["std"] is not None else ""
    shared = "" if stats.get("training_seeds", stats["n"]) == stats["n"] else \
        f"; only {stats['training_seeds']} distinct training seed(s)"
    return f"{stats['mean']:.1f}{spread} (n={stats['n']}{shared})"


def _budget_lines(records: list[dict]) -> list[str]:
    lines = []
    for agent in _agents(records):
        runs = [r for r in records if r["agent"] == agent]

        def span(values, fmt):
            values = [v for v in values if v is not None]
            if not values:
                return "not recorded"
            lo, hi = min(values), max(values)
            return fmt(lo) if fmt(lo) == fmt(hi) else f"{fmt(lo)}–{fmt(hi)}"

        steps = span([r["budget"].get("env_steps") for r in runs], lambda v: f"{v:,}")
        updates = span([r["budget"].get("updates") for r in runs], lambda v: f"{v:,}")
        wall = span([r["budget"].get("wall_s") for r in runs], lambda v: f"{v / 60:.0f} min")
        episodes = span([r["eval"]["episodes"] for r in runs], str)
        presets = ", ".join(sorted({str(r.get("preset")) for r in runs}))
        kinds = ", ".join(sorted({r["kind"] for r in runs}))
        # one entry per kind of reward: a hand-written program per task reads as config/rewards/manual/<task>.py
        rewards = "; ".join(sorted({re.sub(r"manual/[\w]+\.py", "manual/<task>.py", r["reward_source"]["label"])
                                    for r in runs}))
        demos = span([r.get("inputs", {}).get("demos") for r in runs], str)
        mae = span([r.get("inputs", {}).get("mae_steps") for r in runs], lambda v: f"{v:,}")
        mae = "encoder steps not recorded" if mae == "not recorded" else f"encoder pretrained {mae} steps"
        demos = "expert demos not recorded" if demos == "not recorded" else f"{demos} expert demos"
        lines.append(f"- **{agent}**: {steps} env steps, {updates} learner updates, {wall} wall per run "
                     f"({kinds}, preset {presets}); {demos}, {mae}; "
                     f"{episodes} evaluation episodes per run; reward: {rewards}")
    return lines


def build_table(records: list[dict], generated_at: str | None = None) -> str:
    """TABLE.md's Markdown for ``records`` (module docstring for the layout)."""
    short, long = _tasks()
    extra = sorted({r["task"] for r in records} - set(short) - set(long))
    long = long + extra
    agents = _agents(records)
    stats = cell_stats(records)
    stamp = generated_at or datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    out = ["# Results: success rate (%) on held-out seeds", "",
           f"Rebuilt by `robohorizon table` from {len(records)} evaluated run(s) in "
           f"{len({r.get('json_file') for r in records})} JSON file(s) of this folder on "
           f"{stamp}; do not edit by hand. Each cell: mean ± std over training seeds (n = runs), success = any step of "
           f"an episode succeeds, the front-view policy without exploration, on seeds disjoint from every demo and "
           f"training-episode seed. An empty cell has no run behind it.", "",
           "**Budget per run** (as each run recorded it):", *(_budget_lines(records) or ["- (no runs)"]), "",
           f"Short-horizon tasks = the sim tasks with <= {SHORT_HORIZON_MAX_STAGES} stages (= the paper's 4 short "
           f"RLBench tasks); long-horizon = more stages (the paper's 6 long RLBench tasks, then its 3 FurnitureBench "
           f"tasks: {', '.join(FURNITUREBENCH_TASKS)}, our PyBullet analogues; docs/sim.md).", ""]
    if not agents:
        return "\n".join(out + ["No results yet: `robohorizon eval --run DIR --results benchmarks/results`.", ""])
    weightless = [a for a in NEEDS_WEIGHTS if a not in agents]
    if weightless:
        out += [f"**{', '.join(NEEDS_WEIGHTS[a] for a in weightless)}** ({', '.join(weightless)}): not run -- "
                f"{'they need' if len(weightless) > 1 else 'it needs'} frozen pre-trained weights that cannot be "
                "downloaded on this machine; give a local checkpoint with `--agent-set sense.pretrained_checkpoint="
                f"PATH` (config/agents/{weightless[0]}.yaml). Their cells say \"{NEEDS_WEIGHTS_CELL}\" where the "
                "other agents have runs.", ""]
    tasks_run = {r["task"] for r in records}
    out += ["| task | stages | " + " | ".join(agents + weightless) + " |",
            "|---|---|" + "---|" * (len(agents) + len(weightless))]
    for group, tasks in (("Short", short), ("Long", long)):
        for task in tasks:
            horizon = make_task(task).spec.horizon if task in TASKS else "?"
            cells = [format_cell(stats.get((task, a))) for a in agents]
            cells += [NEEDS_WEIGHTS_CELL if task in tasks_run else "" for _ in weightless]
            out.append(f"| {task} | {horizon} | " + " | ".join(cells) + " |")
        avg_cells = []
        for a in agents:
            means = [stats[(t, a)]["mean"] for t in tasks if (t, a) in stats]
            cover = "" if len(means) == len(tasks) else f" ({len(means)}/{len(tasks)} tasks)"
            avg_cells.append(f"**{sum(means) / len(means):.1f}**{cover}" if means else "")
        out.append(f"| **{group} avg.** | | " + " | ".join(avg_cells + [""] * len(weightless)) + " |")
    out += ["", "## Runs behind the cells", "",
            "| task | agent | run | kind | training seed | env steps | updates | wall | episodes | success % "
            "(95% CI) | furthest stage (mean) | stage k reached (% of episodes) | reward | JSON |", "|---" * 14 + "|"]
    for r in sorted(records, key=lambda r: (r["task"], r["agent"], r["run_dir"])):
        b, e = r["budget"], r["eval"]
        lo, hi = r.get("success_ci95", [None, None])
        ci = f" ({100 * lo:.0f}–{100 * hi:.0f})" if lo is not None else ""
        wall = f"{b['wall_s'] / 60:.0f} min" if b.get("wall_s") is not None else "—"
        out.append(f"| {r['task']} | {r['agent']} | `{r['run_name']}` | {r['kind']} | {r['training_seed']} | "
                   f"{b.get('env_steps', 0):,} | {b.get('updates', 0):,} | {wall} | {e['episodes']} | "
                   f"{100 * e['success_rate']:.1f}{ci} | {e['max_stage_mean']:.2f} | {_stage_cell(e)} | "
                   f"{r['reward_source']['label']} | "
                   f"{r.get('json_file', '')} |")
    return "\n".join(out) + "\n"


def _stage_cell(e: dict) -> str:
    """Stage 1, 2, ... reached by what % of the evaluation episodes, e.g. "30 / 8" (where a failing task stops)."""
    return " / ".join(f"{100 * x:.0f}" for x in e.get("stage_reached") or []) or "—"


def write_table(folder: str | os.PathLike, out: str | os.PathLike | None = None) -> Path:
    """Rebuild ``folder``/TABLE.md (or ``out``) from ``folder``'s JSONs."""
    path = Path(out) if out else Path(folder) / "TABLE.md"
    atomic_write_text(path, build_table(load_results(folder)))
    return path
