"""The one-process training loop: demo-only pretraining, then env steps and learner updates alternating.

    loop = TrainLoop(cfg, run_dir, collector, learner, policy, replay, metrics, agent="dreamer")
    loop.restore()                          # --resume: counters + learner checkpoint (the replay is on disk)
    loop.run(stop=lambda: interrupted)      # returns "done" or "stopped" (a resumable checkpoint is written)

Phases (MV-MWM, ../shared/design/MVMWM_DEFAULTS.md): ``pretrain_updates`` agent updates on demo batches only
(no random prefill), then one update per ``train_ratio`` env steps with online episodes going into the replay's
online pool. The BC-alone baseline (agent "bc") has only the demo phase: ``bc_updates`` updates, evaluated every
``bc_eval_every_updates``. :meth:`env_step` and :meth:`update` are separate calls, so the actor/learner graph (actors
and a learner in separate nodes) can be measured against the same two costs.

Checkpoint: RUN_DIR/checkpoint/learner.pt (``Learner.save``) then RUN_DIR/loop_state.json (the counters), both
atomic. An episode in progress at a checkpoint is not in the replay; a resumed run starts a fresh episode (its
steps stay counted in ``env_steps``: they were taken).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections import deque
from pathlib import Path
from typing import Callable

from robohorizon_nodes.data.atomic import atomic_write
from robohorizon_nodes.data.episode import episode_summary
from robohorizon_nodes.train.agent_kinds import agent_kind
from robohorizon_nodes.train.collect import Collector
from robohorizon_nodes.train.config import TrainConfig
from robohorizon_nodes.train.evaluate import eval_seeds, evaluate
from robohorizon_nodes.train.metrics import MetricsLog, plot_curve
from robohorizon_nodes.train.update_schedule import UpdateSchedule

STATE_FILE = "loop_state.json"
LEARNER_FILE = "checkpoint/learner.pt"


@dataclasses.dataclass
class LoopState:
    env_steps: int = 0              # online env steps taken (evaluation steps are not counted)
    updates: int = 0                # learner update calls (skipped non-finite ones too), demo-only included
    pretrain_updates: int = 0       # of which demo-only
    episodes: int = 0               # online episodes finished (and in the replay)
    episodes_started: int = 0       # online episode i starts from seed train_seed_base + i
    last_eval_env_steps: int = -1   # env steps (bc: updates) at the last periodic evaluation
    wall_s: float = 0.0             # wall time of all sessions so far
    finished: bool = False          # the run reached its end (and wrote its final evaluation, if it has one)

    def save(self, path: Path) -> None:
        atomic_write(path, lambda f: f.write(json.dumps(dataclasses.asdict(self), indent=1).encode()))

    @classmethod
    def load(cls, path: Path) -> "LoopState":
        return cls(**json.loads(Path(path).read_text()))


class TrainLoop:
    def __init__(self, cfg: TrainConfig, run_dir: str | os.PathLike, collector: Collector, learner, policy, replay,
                 metrics: MetricsLog, agent: str = "dreamer", printer: Callable[[str], None] = print,
                 batch_shape: tuple[int, int] | None = None):
        self.kind = agent_kind(agent)           # ValueError naming the known kinds
        self.cfg, self.run_dir, self.agent = cfg, Path(run_dir), agent
        self.collector, self.learner, self.policy, self.replay = collector, learner, policy, replay
        self.metrics, self.print = metrics, printer
        self.batch_shape = batch_shape          # (sequences, steps) per batch; None = the replay's config
        self.state = LoopState()
        self._recent = deque(maxlen=10)
        self._window = {"t": time.monotonic(), "env_steps": 0, "updates": 0, "env_s": 0.0, "update_s": 0.0}
        self._last_update_metrics: dict = {}
        self._session_start = time.monotonic()
        self._wall_at_start = 0.0
        self._last_checkpoint_updates = 0
        self._last_checkpoint_t = time.monotonic()

    # ---- persistence ---------------------------------------------------------------------------------------
    def checkpoint(self) -> None:
        (self.run_dir / "checkpoint").mkdir(parents=True, exist_ok=True)
        self.learner.save(self.run_dir / LEARNER_FILE)
        self.state.wall_s = self._wall_at_start + time.monotonic() - self._session_start
        self.state.save(self.run_dir / STATE_FILE)
        self._last_checkpoint_updates = self.state.updates
        self._last_checkpoint_t = time.monotonic()

    def restore(self) -> bool:
        """Counters and learner from RUN_DIR; False when the run has no checkpoint yet."""
        if not (self.run_dir / STATE_FILE).is_file():
            return False
        self.state = LoopState.load(self.run_dir / STATE_FILE)
        self.learner.restore(self.run_dir / LEARNER_FILE)
        calls = self.learner.updates + getattr(self.learner, "skipped_updates", 0)
        if calls != self.state.updates:
            raise ValueError(f"{self.run_dir}: learner checkpoint has {calls} update calls, "
                             f"loop_state.json {self.state.updates}")
        self._wall_at_start = self.state.wall_s
        self.metrics.wall_offset_s = self.state.wall_s
        self._last_checkpoint_updates = self.state.updates
        self.sync_policy()
        return True

    def sample(self, demo_only: bool) -> dict:
        b, t = self.batch_shape if self.batch_shape is not None else (None, None)
        return self.replay.sample(batch_size=b, seq_len=t, demo_only=demo_only)

    def sync_policy(self) -> None:
        self.policy.load_weights(self.learner.export_policy())

    # ---- the two separable calls ---------------------------------------------------------------------------
    def update(self, demo_only: bool) -> dict:
        """One learner update on a replay batch (demo pool only when ``demo_only``)."""
        t0 = time.monotonic()
        batch = self.sample(demo_only=demo_only)
        metrics = self.learner.update(batch)
        self.state.updates += 1
        self.state.pretrain_updates += int(demo_only and self.kind.online)
        if self.state.updates % self.cfg.policy_sync_every == 0:
            self.sync_policy()
        self._window["update_s"] += time.monotonic() - t0
        self._window["updates"] += 1
        self._last_update_metrics = metrics
        return metrics

    def env_step(self):
        """One online env step with exploration; the finished episode's summary when it ended (it is then in
        the replay's online pool)."""
        t0 = time.monotonic()
        if not self.collector.active:
            self.collector.start(self.cfg.train_seed_base + self.state.episodes_started, explore=True)
            self.state.episodes_started += 1
        episode = self.collector.step()
        self.state.env_steps += 1
        summary = None
        if episode is not None:
            self.replay.insert(episode, demo=False, key=f"online-{self.state.episodes_started - 1:07d}",
                               front_feat=self.collector.last_front_feat)
            self.state.episodes += 1
            summary = episode_summary(episode)
            self._recent.append(summary)
            self.metrics.write("episode", self.state.env_steps, self.state.updates,
                               {k: summary[k] for k in ("return", "success", "steps", "max_stage", "seed")})
        self._window["env_s"] += time.monotonic() - t0
        self._window["env_steps"] += 1
        return summary

    # ---- evaluation, progress ------------------------------------------------------------------------------
    def evaluate(self, episodes: int, tag: str) -> dict:
        t0 = time.monotonic()
        result = evaluate(self.collector, eval_seeds(self.cfg.eval_seed_base, episodes))
        result["eval_s"] = round(time.monotonic() - t0, 2)
        row = {k: v for k, v in result.items() if isinstance(v, (int, float))}
        row |= {f"stage_reached_{k + 1}": v for k, v in enumerate(result["stage_reached"])} | {"tag": tag}
        self.metrics.write("eval", self.state.env_steps, self.state.updates, row)
        self.print(f"[eval {tag}] {result['episodes']} episodes (seeds {result['seeds'][0]}..{result['seeds'][-1]}):"
                   f" success {100 * result['success_rate']:.0f}%, return {result['return_mean']:.2f}, furthest stage "
                   f"{result['max_stage_mean']:.2f} (reached per stage: "
                   f"{', '.join(f'{100 * s:.0f}%' for s in result['stage_reached'])}), {result['eval_s']:.0f} s")
        return result

    def progress(self, phase: str, force: bool = False) -> None:
        now = time.monotonic()
        w = self._window
        dt = now - w["t"]
        if dt < self.cfg.log_every_s and not force:
            return
        recent = list(self._recent)
        ret = sum(r["return"] for r in recent) / len(recent) if recent else float("nan")
        suc = sum(r["success"] for r in recent) / len(recent) if recent else float("nan")
        values = {"env_steps_per_s": w["env_steps"] / dt, "updates_per_s": w["updates"] / dt,
                  "env_s": w["env_s"], "update_s": w["update_s"], "window_s": dt,
                  # per-call costs, the numbers a distributed graph must beat
                  "env_step_ms": 1e3 * w["env_s"] / max(w["env_steps"], 1),
                  "update_ms": 1e3 * w["update_s"] / max(w["updates"], 1)}
        values |= {("learner_" + k if k == "updates" else k): v for k, v in self._last_update_metrics.items()
                   if isinstance(v, (int, float))}
        self.metrics.write("progress", self.state.env_steps, self.state.updates, values | {"phase": phase})
        s = self.state
        self.print(f"[{phase}] env {s.env_steps}/{self.cfg.steps if self.agent == 'dreamer' else 0} "
                   f"upd {s.updates} ep {s.episodes} | return(last {len(recent)}) {ret:.2f} success {suc:.2f} | "
                   f"{values['updates_per_s']:.2f} upd/s ({values['update_ms']:.0f} ms each) "
                   f"{values['env_steps_per_s']:.1f} env/s ({values['env_step_ms']:.1f} ms each)"
                   + "".join(f" | {k} {values[k]:.3g}" for k in ("wm_loss", "bc_loss", "actor_entropy") if k in values))
        self._window = {"t": now, "env_steps": 0, "updates": 0, "env_s": 0.0, "update_s": 0.0}

    def _maybe_checkpoint(self) -> None:
        if (self.state.updates - self._last_checkpoint_updates >= self.cfg.checkpoint_every
                or time.monotonic() - self._last_checkpoint_t >= self.cfg.checkpoint_every_s):
            self.checkpoint()

    # ---- the schedule --------------------------------------------------------------------------------------
    def run(self, stop: Callable[[], bool] = lambda: False) -> str:
        """Run to the configured end; "done" after the final evaluation, "stopped" when ``stop()`` turned true
        (a checkpoint is written either way)."""
        cfg, s = self.cfg, self.state
        self.sync_policy()
        # an offline kind (BC alone) has only the demo phase; its updates are all demo updates
        schedule = UpdateSchedule(self.kind.demo_updates(cfg), cfg.train_ratio)
        demo_phase = schedule.pretrain_updates
        if self.kind.online:   # a demo-only run (no env step yet) resumed with more pretrain_updates goes on
            target_reached = s.env_steps >= cfg.steps and (s.env_steps > 0 or s.pretrain_updates >= demo_phase)
        else:
            target_reached = s.updates >= demo_phase
        if s.finished and target_reached:
            return "done"
        s.finished = False                    # a resumed run with a larger --steps goes on
        while schedule.demo_only(s.pretrain_updates if self.kind.online else s.updates):
            if stop():
                return self._stop()
            self.update(demo_only=True)
            if not self.kind.online and s.updates % cfg.bc_eval_every_updates == 0 and s.updates < demo_phase:
                self.evaluate(cfg.eval_episodes, "periodic")
                s.last_eval_env_steps = s.updates
            self.progress("demo-pretrain" if self.kind.online else self.agent)
            self._maybe_checkpoint()
        if self.kind.online:
            while s.env_steps < cfg.steps:
                if stop():
                    return self._stop()
                summary = self.env_step()
                while schedule.rl_update_due(s.updates - s.pretrain_updates, s.env_steps):
                    self.update(demo_only=False)
                if summary is not None and s.env_steps - max(s.last_eval_env_steps, 0) >= cfg.eval_every:
                    self.evaluate(cfg.eval_episodes, "periodic")
                    s.last_eval_env_steps = s.env_steps
                self.progress("rl")
                self._maybe_checkpoint()
        if self._window["env_steps"] or self._window["updates"]:
            self.progress("final", force=True)
        self.checkpoint()
        if cfg.final_eval_episodes:
            result = self.evaluate(cfg.final_eval_episodes, "final")
            result |= {"agent": self.agent, "env_steps": s.env_steps, "updates": s.updates,
                       "task": self.collector.env.task.spec.name}
            atomic_write(self.run_dir / "eval.json", lambda f: f.write(json.dumps(result, indent=1).encode()))
        else:   # an eval.json of an earlier, shorter segment of this run would describe another policy
            (self.run_dir / "eval.json").unlink(missing_ok=True)
        self.plot()
        s.finished = True
        self.checkpoint()
        return "done"

    def _stop(self) -> str:
        self.checkpoint()
        self.plot()
        return "stopped"

    def plot(self) -> Path:
        x = "env_steps" if self.kind.online else "updates"
        return plot_curve(self.run_dir / "metrics.jsonl", self.run_dir / "curve.png", x=x,
                          title=f"{self.collector.env.task.spec.name}: {self.agent}, {self.state.env_steps} env steps, "
                                f"{self.state.updates} updates")

