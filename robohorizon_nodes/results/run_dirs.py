"""A training run directory read back for evaluation: task, agent, frozen MAE, the policy checkpoint, the reward
program, the budget as recorded and every seed the run learned from.

    info = read_run("runs/pob/dreamer")      # RunDirError (a ValueError) saying what is missing or unreadable
    info.kind                                # "in-process" (robohorizon train --in-process) or "graph"
    info.checkpoint                          # RUN/checkpoint/learner.pt or RUN/learner/learner.pt
    info.budget                              # {"env_steps", "updates", "wall_s", ..., "source"}
    info.demo_seeds, info.training_seeds     # sorted ints: demo start states, online training-episode start states

Two layouts. **in-process** (train/loop.py): ``run.json`` (task, agent, preset, mae, demos, config = the TrainConfig),
``loop_state.json`` (counters, wall_s), ``checkpoint/learner.pt`` (``Learner.save`` or ``BCLearner.save``),
``reward_program.py``, ``metrics.jsonl``, ``replay/manifest.json``. Online episode i started from seed
``train_seed_base + i`` for i < ``episodes_started``.
**graph** (graph/launcher.py, start_graph.sh or `robohorizon train`): ``config.yaml`` (``graph``: task, mae, demos,
resolution, seed; ``sections``: every config section as run), ``supervisord.conf`` (each actor's command line with its
``seed_base``), ``learner/learner.pt`` (``Learner.state_dict`` + ``graph`` counters: env_steps, version),
``actors/<id>/episode_id.json`` (a DurableCounter: that actor's episodes ran seeds ``seed_base + 1 .. value``),
``reward/pair<i>/<task>/{reward_program.py, gate_report.json}`` (each reward node's gated program), ``logs/``,
``replay/manifest.json``; ``run.json`` too when `robohorizon train` started it. Both replays list the seed of every
stored episode and its pool, and keep the seeds of every episode they ever committed (``committed_seeds``: evicted
ones too), so a second host's actors (not in this directory) are covered as well. Training seeds are the union of
every durable record: the loop's or the actors' counters and the replay's.
Relative ``mae``/``demos`` paths are as the trainer's working directory saw them: resolved against the current
directory, else against the run directory's ancestors (a run in REPO/runs/... trained from REPO).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import re
import shlex
from pathlib import Path
from typing import Any

import torch
import yaml

from robohorizon_nodes.config import ConfigError, from_dict, load_section
from robohorizon_nodes.data.episode_store import EpisodeStore
from robohorizon_nodes.data.replay_storage import committed_seeds, stored_layout
from robohorizon_nodes.graph.progress import LOG_STAMP, GraphProgress
from robohorizon_nodes.recognize.compiler import compile_reward_program
from robohorizon_nodes.recognize.hand_rewards import manual_reward_source, sparse_reward_source
from robohorizon_nodes.sim.config import SimConfig
from robohorizon_nodes.sim.tasks import make_task
from robohorizon_nodes.train.config import TrainConfig

IN_PROCESS_CHECKPOINT = "checkpoint/learner.pt"     # train/loop.py LEARNER_FILE
GRAPH_CHECKPOINT = "learner/learner.pt"             # graph_spec: learner run_dir RUN/learner, graph/learner_cycle CHECKPOINT


class RunDirError(ValueError):
    """A directory that is not a readable training run (what is missing is in the message)."""


@dataclasses.dataclass
class RunInfo:
    run_dir: Path
    kind: str                       # "in-process" | "graph"
    task: str
    agent: str                      # the trainer's agent kind: "dreamer" | "bc"
    preset: str | None
    mae: str                        # resolved pretraining run dir, or random:<seed>
    demos: Path | None
    checkpoint: Path
    train_cfg: Any                  # TrainConfig as run
    sim_cfg: Any                    # SimConfig as run (resolution: the MAE's, set by the evaluator)
    training_seed: int              # learner/policy initialisation seed (in-process) or the graph's --seed
    reward_program: Path
    reward_source: dict
    budget: dict
    demo_seeds: list[int]
    training_seeds: list[int]
    notes: list[str] = dataclasses.field(default_factory=list)


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise RunDirError(f"{path}: unreadable ({exc})") from exc


def resolve_input(path: str | None, run_dir: Path) -> str | None:
    """An input path recorded by the trainer, made usable from here (see the module docstring)."""
    if not path or str(path).startswith("random:") or Path(path).is_absolute():
        return path
    if Path(path).exists():
        return str(Path(path).absolute())
    for parent in run_dir.absolute().parents:
        if (parent / path).exists():
            return str(parent / path)
    return path


def _train_cfg(values: dict, where: str, notes: list[str]):
    known = {f.name for f in dataclasses.fields(TrainConfig)}
    dropped = sorted(set(values) - known)
    if dropped:
        notes.append(f"{where}: train config keys no longer in TrainConfig, ignored: {dropped}")
    try:
        return from_dict(TrainConfig, {k: v for k, v in values.items() if k in known}, where=where)
    except ConfigError as exc:
        raise RunDirError(str(exc)) from exc


def open_replay(info: RunInfo):
    """The run's replay opened read-only (no encoder: it inserts nothing; its cameras are the stored ones), with the
    run's replay preset at the resolution the replay was stored at, for tools that sample the run's own batches."""
    from robohorizon_nodes.data.replay import Replay  # noqa: PLC0415
    from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter  # noqa: PLC0415

    root = info.run_dir / "replay"
    layout = stored_layout(root)
    if layout is None:
        raise RunDirError(f"{info.run_dir}: no replay/manifest.json to sample from")
    cfg = load_section("replay", preset=info.train_cfg.replay_preset, overrides={"resolution": layout["resolution"]})
    return Replay(root, cfg, None, KeyHorizonSegmenter.from_config(load_section("sense")), info.sim_cfg.max_delta_m)


def open_world_model_run(run_dir: str | Path, needs: str):
    """(RunInfo, its checkpoint's Learner, its replay read-only) of a joint-agent (world-model) run, for tools that
    probe a trained learner on its own batches; RunDirError for another agent's run, saying the tool ``needs``."""
    from robohorizon_nodes.act.learner import Learner  # noqa: PLC0415

    info = read_run(run_dir)
    if info.agent != "dreamer":
        raise RunDirError(f"{run_dir} trained agent {info.agent!r}; {needs}")
    return info, Learner.load(info.checkpoint), open_replay(info)


def read_run(run_dir: str | Path) -> RunInfo:
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunDirError(f"--run {run_dir}: no such directory")
    run_json = run_dir / "run.json"
    if (run_dir / "config.yaml").is_file() and (run_dir / "supervisord.conf").is_file():
        return _read_graph(run_dir, _read_json(run_json) if run_json.is_file() else None)
    if run_json.is_file():
        run = _read_json(run_json)
        if run.get("mode", "in-process") == "graph":
            raise RunDirError(f"{run_dir}: run.json says a graph run, but config.yaml/supervisord.conf are missing "
                              f"(the graph never started?)")
        return _read_in_process(run_dir, run)
    raise RunDirError(f"--run {run_dir}: not a training run (no run.json of `robohorizon train --in-process`, no "
                      f"config.yaml + supervisord.conf of a graph run)")


def _check_checkpoint(path: Path, run_dir: Path) -> Path:
    if not path.is_file():
        raise RunDirError(f"{run_dir}: no policy checkpoint {path.relative_to(run_dir)} (the learner never "
                          f"checkpointed: too early, or not a finished run)")
    return path


def _read_in_process(run_dir: Path, run: dict) -> RunInfo:
    notes: list[str] = []
    for key in ("task", "agent", "mae"):
        if key not in run:
            raise RunDirError(f"{run_dir / 'run.json'}: no {key!r}")
    cfg = _train_cfg(run.get("config", {}), str(run_dir / "run.json"), notes)
    state_path = run_dir / "loop_state.json"
    if not state_path.is_file():
        raise RunDirError(f"{run_dir}: no loop_state.json (the trainer never checkpointed)")
    state = _read_json(state_path)
    checkpoint = _check_checkpoint(run_dir / IN_PROCESS_CHECKPOINT, run_dir)
    if not state.get("finished"):
        notes.append(f"the run was stopped before its end ({state['env_steps']} of {cfg.steps} env steps); "
                     f"evaluating its last checkpoint")
    budget = {"env_steps": int(state["env_steps"]), "updates": int(state["updates"]),
              "pretrain_updates": int(state.get("pretrain_updates", 0)), "episodes": int(state.get("episodes", 0)),
              "wall_s": float(state.get("wall_s", 0.0)), "finished": bool(state.get("finished", False)), "source": "loop_state.json"}
    demos = resolve_input(run.get("demos"), run_dir)
    started = int(state.get("episodes_started", 0))
    training = set(range(cfg.train_seed_base, cfg.train_seed_base + started))
    demo_seeds = set(_store_seeds(demos, run["task"]) if demos else [])
    replay_demo, replay_online = _replay_seeds(run_dir / "replay")
    program = run_dir / "reward_program.py"
    return RunInfo(run_dir=run_dir.absolute(), kind="in-process", task=run["task"], agent=run["agent"],
                   preset=run.get("preset"), mae=resolve_input(run["mae"], run_dir), demos=Path(demos) if demos else None,
                   checkpoint=checkpoint, train_cfg=cfg, sim_cfg=load_section("sim", preset="cpu"),  # cli/train.py's
                   training_seed=int(cfg.seed), reward_program=program,
                   reward_source=reward_source(program, run["task"], None, run.get("reward")),
                   budget=budget, demo_seeds=sorted(demo_seeds | replay_demo),
                   training_seeds=sorted(training | replay_online), notes=notes)


def _read_graph(run_dir: Path, run: dict | None) -> RunInfo:
    notes: list[str] = []
    try:
        config = yaml.safe_load((run_dir / "config.yaml").read_text())
        graph, sections = config["graph"], config["sections"]
    except (OSError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise RunDirError(f"{run_dir / 'config.yaml'}: not a graph run record ({exc})") from exc
    task = graph["task"]
    if not graph.get("mae"):
        raise RunDirError(f"{run_dir}: config.yaml records no mae (an actors-only graph: evaluate the run that holds "
                          f"the learner)")
    cfg = _train_cfg(sections["train"]["values"], str(run_dir / "config.yaml"), notes)
    try:
        sim_cfg = from_dict(SimConfig, sections["sim"]["values"], where=f"{run_dir / 'config.yaml'}: sim")
    except (ConfigError, KeyError) as exc:
        raise RunDirError(f"{run_dir / 'config.yaml'}: sim section unreadable ({exc})") from exc
    checkpoint = _check_checkpoint(run_dir / GRAPH_CHECKPOINT, run_dir)
    state = torch.load(checkpoint, map_location="cpu", weights_only=False)
    counters = state.get("graph", {})
    budget = {"env_steps": int(counters.get("env_steps", 0)),
              "updates": int(state["updates"]) + int(state.get("skipped_updates", 0)),
              "pretrain_updates": min(int(cfg.pretrain_updates), int(state["updates"])),
              "policy_version": int(counters.get("version", 0)), "wall_s": _log_span_s(run_dir / "logs"),
              "source": "learner/learner.pt (env steps: the replay's online_steps_inserted the learner last saw; "
                        "wall_s: first to last node log line)"}
    try:
        snap = GraphProgress(run_dir).poll()
        budget |= {"actor_env_steps_logged": int(snap.env_steps), "episodes": int(snap.episodes)}
    except (OSError, ValueError, AttributeError) as exc:
        notes.append(f"actor logs unreadable: {exc}")
    demos = resolve_input(graph.get("demos"), run_dir)
    actor_seeds = _graph_actor_seeds(run_dir)
    demo_seeds = set(_store_seeds(demos, task) if demos else [])
    replay_demo, replay_online = _replay_seeds(run_dir / "replay")
    programs = sorted((run_dir / "reward").glob(f"pair*/{task}/reward_program.py"))
    program = programs[0] if programs else run_dir / "reward_program.py"
    if len({p.read_bytes() for p in programs}) > 1:
        notes.append(f"the reward nodes hold different programs: {[str(p) for p in programs]}; using {program}")
    gate = program.parent / "gate_report.json"
    return RunInfo(run_dir=run_dir.absolute(), kind="graph", task=task, agent=(run or {}).get("agent", "dreamer"),
                   preset=sections["train"].get("preset"), mae=resolve_input(str(graph["mae"]), run_dir),
                   demos=Path(demos) if demos else None, checkpoint=checkpoint, train_cfg=cfg, sim_cfg=sim_cfg,
                   training_seed=int(graph.get("seed", 0)), reward_program=program,
                   reward_source=reward_source(program, task, _read_json(gate) if gate.is_file() else None,
                                               (run or {}).get("reward")),
                   budget=budget, demo_seeds=sorted(demo_seeds | replay_demo),
                   training_seeds=sorted(actor_seeds | replay_online), notes=notes)


def _hand_written_variant(source: str, task: str) -> str | None:
    """"manual" / "sparse" when ``source`` is exactly that hand-written program of ``task`` (recognize/hand_rewards),
    else None: a run's program file says which reward it trained with, whatever its run.json recorded."""
    candidates = {"manual": lambda: manual_reward_source(task), "sparse": lambda: sparse_reward_source(
        make_task(task).spec)}
    for name, make in candidates.items():
        try:
            if source == make():
                return name
        except ValueError:                       # no hand-written program of this task
            continue
    return None


def _store_seeds(demos: str, task: str) -> list[int]:
    if not (Path(demos) / "meta" / "info.json").is_file():
        raise RunDirError(f"demo store {demos} (recorded by the run) is gone; the evaluation cannot check that its "
                          f"seeds are held out")
    store = EpisodeStore(demos, create=False)
    return [int(store.index[i]["seed"]) for i in store.indices_of(task)]


def _replay_seeds(root: Path) -> tuple[set[int], set[int]]:
    """(demo-pool seeds, online-pool seeds) of every episode the replay ever committed: the episodes its manifest
    lists and its durable ``committed_seeds`` record, which keeps the seeds of evicted episodes (replay_storage)."""
    manifest_path = root / "manifest.json"
    if not manifest_path.is_file():
        return set(), set()
    manifest = _read_json(manifest_path)
    pools: dict[str, set[int]] = {"demo": set(), "online": set()}
    for e in manifest.get("entries", []):
        pools.setdefault(e.get("pool", "online"), set()).add(int(e["seed"]))
    for pool, ranges in committed_seeds(manifest).items():
        for lo, hi in ranges:
            pools.setdefault(pool, set()).update(range(int(lo), int(hi) + 1))
    return pools["demo"], pools["online"]


def _graph_actor_seeds(run_dir: Path) -> set[int]:
    """seed_base + 1..episode_id of every actor program in supervisord.conf (its argv as run)."""
    seeds: set[int] = set()
    conf = (run_dir / "supervisord.conf").read_text()
    for name, command in re.findall(r"^\[program:(actor_\d+)\]\s*\ncommand\s*=\s*(.+)$", conf, flags=re.M):
        argv = shlex.split(command)
        params = dict(a.split(":=", 1) for a in argv if ":=" in a)     # later -p of the same name wins, as in rcl
        actor_id = params.get("actor_id", "actor" + name.split("_")[1])
        seed_base = int(params.get("seed_base", 1_000_000))           # actor_node's PARAMETERS default
        counter = run_dir / "actors" / actor_id / "episode_id.json"
        last = int(_read_json(counter)["value"]) if counter.is_file() else 0
        seeds |= set(range(seed_base + 1, seed_base + last + 1))
    return seeds


def _log_span_s(log_dir: Path) -> float | None:
    """Seconds from the first to the last stamped node log line (a resumed run's idle gap included)."""
    stamps = []
    for log in sorted(log_dir.glob("*.log")):
        first = last = None
        with open(log, errors="replace") as f:
            for line in f:
                m = LOG_STAMP.match(line)
                if m:
                    last = float(m.group("stamp"))
                    first = last if first is None else first
        stamps += [s for s in (first, last) if s is not None]
    return round(max(stamps) - min(stamps), 1) if stamps else None


def reward_source(program: Path, task: str, gate_report: dict | None, declared: dict | None = None) -> dict:
    """Which reward the run trained with: the program's sha256, the backend/model its gate report (or the run's
    own ``reward`` record) names, and whether its source is exactly the offline plan compiler's for the task."""
    if not program.is_file():
        raise RunDirError(f"{program.parent}: no reward program {program.name} (the run's rewards are unknown)")
    source = program.read_text()
    compiled = compile_reward_program(make_task(task).spec, load_section("recognize"))
    out = {"program": str(program), "program_sha256": hashlib.sha256(source.encode()).hexdigest(),
           "is_plan_compiler_program": source == compiled}
    if declared:
        out |= {"declared": declared}
    hand = _hand_written_variant(source, task)
    if gate_report:
        out |= {"backend": gate_report.get("backend"), "model": gate_report.get("model")}
    elif source == compiled:
        out |= {"backend": "offline", "model": "plan-compiler"}
    elif hand:
        out |= {"backend": hand, "model": "hand-written"}
    else:
        out |= {"backend": "unknown", "model": "unknown"}
    label = (declared or {}).get("label") or (
        "offline plan compiler" if out["backend"] == "offline" else
        f"hand-written (config/rewards/manual/{task}.py)" if hand == "manual" else
        "sparse (success only)" if hand == "sparse" else f"{out['backend']} {out['model']}")
    out["label"] = label
    return out
