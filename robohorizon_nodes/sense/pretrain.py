"""KMV-MAE pretraining on stored expert demos (paper §3.3), and loading the frozen encoder for the world model.

    run = KMVMAEPretrainer(cfg, run_dir, train_episodes, train_rewards, held_episodes, held_rewards)
    run.train(steps)                       # tqdm bar, TensorBoard scalars, checkpoints, PNG grids, eval.json
    model = load_pretrained(run_dir)       # KMVMAE in eval mode; model.encode_front(images) -> (B, N, D)

Run directory:
    RUN_DIR/checkpoint.pt      model, optimiser, step, every RNG state, config (written atomically)
    RUN_DIR/config.json        the SenseConfig used
    RUN_DIR/tb/                TensorBoard scalars (train/*, eval/*)
    RUN_DIR/images/step_XXXXXX.png   held-out key-horizons: masked input / reconstruction / target, 4 views
    RUN_DIR/eval.json          the latest held-out evaluation (reconstruction MSE, reward Pearson r)

Rewards: ``reward_source="auto"`` labels the demos with the Recognize stage's gated offline reward program
(:func:`label_rewards`), falling back to stored columns; which source was used is logged and in eval.json.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import random
import time
from pathlib import Path

import numpy as np
import torch

from robohorizon_nodes.config import from_dict
from robohorizon_nodes.data.episode import VIEW_NAMES
from robohorizon_nodes.data.episode_store import EpisodeStore
from robohorizon_nodes.sense.config import SenseConfig
from robohorizon_nodes.sense.key_horizon_batch import KeyHorizonSampler
from robohorizon_nodes.sense.keyframes import KeyHorizonSegmenter
from robohorizon_nodes.sense.kmv_mae import KMVMAE
from robohorizon_nodes.sense.masking import control_setting, front_tokens_keep

CHECKPOINT = "checkpoint.pt"


# ---- data -----------------------------------------------------------------------------------------------------
def load_demos(demo_dirs: list[str], tasks: list[str]) -> dict[str, list]:
    """{task: [Episode, ...]} from one or more EpisodeStore directories, keeping only ``tasks``."""
    found: dict[str, list] = {t: [] for t in tasks}
    for d in demo_dirs:
        store = EpisodeStore(d, create=False)
        for i, row in enumerate(store.index):
            if row["task"] in found:
                found[row["task"]].append(store.load(i))
    missing = [t for t, eps in found.items() if not eps]
    if missing:
        raise ValueError(f"no demos of task(s) {missing} in {demo_dirs}")
    return found


def label_rewards(demos: dict[str, list], source: str = "auto") -> tuple[dict[str, list[np.ndarray]], str]:
    """Per-frame rewards {task: [(T,) float32, ...]} for the demos, and a note of where they came from.

    ``auto``: the Recognize stage's plan-compiler program for each task, gated on these very expert demos, run by
    ``recognize.label.label_episodes``. If that stage is missing or its program fails the gate, fall back per task
    to each episode's ``reward`` column, or, where that is all zero (recorded without a reward program), to the
    completed-stage count ``stage`` (the sparse staged reward the dense programs refine).
    """
    rewards: dict[str, list[np.ndarray]] = {}
    notes = []
    for task, episodes in demos.items():
        if source == "auto":
            try:
                from robohorizon_nodes.recognize.label import gated_offline_program, label_episodes  # noqa: PLC0415

                program = gated_offline_program(_task_spec(task), demos=episodes)
                rewards[task] = [r for r, _ in label_episodes(episodes, program)]
                notes.append(f"{task}: recognize gated offline program")
                continue
            except Exception as exc:  # noqa: BLE001  (any failure of the optional stage means: fall back)
                notes.append(f"{task}: fallback ({type(exc).__name__}: {str(exc)[:120]})")
        if source == "auto" and not any(np.any(ep.reward) for ep in episodes):
            rewards[task] = [np.maximum(ep.stage, 0).astype(np.float32) for ep in episodes]
            notes[-1] += " -> episode.stage"
            continue
        rewards[task] = [ep.reward.astype(np.float32) for ep in episodes]
        if source == "auto":
            notes[-1] += " -> episode.reward"
        else:
            notes.append(f"{task}: episode.reward")
    return rewards, "; ".join(notes)


def _task_spec(name: str):
    """The TaskSpec of a simulator task: from the registry, else from ``sim/tasks/<name>.py`` directly (a task
    module can land before its registry line does)."""
    import importlib  # noqa: PLC0415

    from robohorizon_nodes.sim.task import Task  # noqa: PLC0415
    from robohorizon_nodes.sim.tasks import make_task  # noqa: PLC0415

    try:
        return make_task(name).spec
    except KeyError:
        module = importlib.import_module(f"robohorizon_nodes.sim.tasks.{name}")
        for obj in vars(module).values():
            if isinstance(obj, type) and issubclass(obj, Task) and getattr(obj, "spec", None) is not None \
                    and obj.spec.name == name:
                return obj.spec
        raise


def split_holdout(demos: dict[str, list], holdout: int) -> tuple[list, list]:
    """The last ``holdout`` items of every task's list are held out (never trained on)."""
    train, held = [], []
    for task, items in demos.items():
        if len(items) <= holdout:
            raise ValueError(f"task {task}: {len(items)} demos, need more than holdout_episodes={holdout}")
        train += items[: len(items) - holdout]
        held += items[len(items) - holdout:]
    return train, held


def pearson(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, np.float64).ravel(), np.asarray(b, np.float64).ravel()
    if a.std() == 0 or b.std() == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


def _atomic_torch_save(obj, path: Path) -> None:
    tmp = path.with_name(path.name + ".tmp")
    torch.save(obj, tmp)
    os.replace(tmp, path)


# ---- training -------------------------------------------------------------------------------------------------
class KMVMAEPretrainer:
    def __init__(self, cfg: SenseConfig, run_dir: str | os.PathLike, train_episodes: list, train_rewards: list,
                 held_episodes: list, held_rewards: list, reward_source_used: str = "episode.reward"):
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        (self.run_dir / "images").mkdir(parents=True, exist_ok=True)
        segmenter = KeyHorizonSegmenter.from_config(cfg)
        self.train_data = KeyHorizonSampler(train_episodes, train_rewards, cfg.frames, cfg.segments, segmenter)
        self.held_data = KeyHorizonSampler(held_episodes, held_rewards, cfg.frames, cfg.segments, segmenter)
        self.reward_source_used = reward_source_used
        torch.manual_seed(cfg.seed)
        random.seed(cfg.seed)
        self.model = KMVMAE(cfg)
        self.optimiser = torch.optim.AdamW(self.model.parameters(), lr=cfg.learning_rate,
                                           weight_decay=cfg.weight_decay, betas=(0.9, 0.95))
        self.rng = np.random.default_rng(cfg.seed)
        self.mask_generator = torch.Generator().manual_seed(cfg.seed)
        self.step = 0

    # -- checkpoints --
    def save(self) -> Path:
        path = self.run_dir / CHECKPOINT
        _atomic_torch_save({
            "model": self.model.state_dict(), "optimiser": self.optimiser.state_dict(), "step": self.step,
            "config": dataclasses.asdict(self.cfg), "numpy_rng": self.rng.bit_generator.state,
            "mask_rng": self.mask_generator.get_state(), "torch_rng": torch.get_rng_state(),
            "python_rng": random.getstate(),
        }, path)
        return path

    def restore(self) -> bool:
        path = self.run_dir / CHECKPOINT
        if not path.is_file():
            return False
        ckpt = torch.load(path, map_location="cpu", weights_only=False)
        arch = ("resolution", "stem_channels", "width", "encoder_depth", "decoder_width", "decoder_depth", "heads",
                "frames", "masking")
        saved = ckpt["config"]
        diff = [k for k in arch if list(np.atleast_1d(saved[k])) != list(np.atleast_1d(getattr(self.cfg, k)))]
        if diff:
            raise ValueError(f"{path}: checkpoint was trained with different {diff}; use its preset or a new --out")
        self.model.load_state_dict(ckpt["model"])
        self.optimiser.load_state_dict(ckpt["optimiser"])
        self.step = int(ckpt["step"])
        self.rng.bit_generator.state = ckpt["numpy_rng"]
        self.mask_generator.set_state(ckpt["mask_rng"])
        torch.set_rng_state(ckpt["torch_rng"])
        random.setstate(ckpt["python_rng"])
        return True

    # -- one update --
    def learning_rate(self, step: int) -> float:
        """Linear warm-up then cosine decay to 10% over ``cfg.steps`` (MAE recipe)."""
        cfg = self.cfg
        if step < cfg.warmup_steps:
            return cfg.learning_rate * (step + 1) / cfg.warmup_steps
        progress = min(1.0, (step - cfg.warmup_steps) / max(1, cfg.steps - cfg.warmup_steps))
        return cfg.learning_rate * (0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * progress)))

    def train_step(self) -> dict[str, float]:
        batch = self.train_data.sample(self.cfg.batch_size, self.rng)
        lr = self.learning_rate(self.step)
        for group in self.optimiser.param_groups:
            group["lr"] = lr
        self.model.train()
        images, rewards = torch.from_numpy(batch.images), torch.from_numpy(batch.rewards)
        # A control batch (cfg.control_batch_fraction; no draw at 0, so literal-paper runs keep their RNG stream):
        # single frames, front view visible, other views hidden -- the setting encode_front is used in.
        control = (self.model.views > 1 and self.cfg.control_batch_fraction > 0
                   and self.rng.random() < self.cfg.control_batch_fraction)
        if control:
            images, rewards, keep = control_setting(images, rewards, self.model.views, self.model.tokens)
            out = self.model(images, rewards, keep=keep)
        else:
            out = self.model(images, rewards, generator=self.mask_generator)
        self.optimiser.zero_grad(set_to_none=True)
        out["loss"].backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(self.model.parameters(), self.cfg.grad_clip)
        self.optimiser.step()
        self.step += 1
        return {"loss": out["loss"].item(), "recon_loss": out["recon_loss"].item(),
                "reward_loss": out["reward_loss"].item(), "grad_norm": float(grad_norm), "lr": lr,
                "control_batch": float(control)}

    # -- held-out evaluation --
    @torch.no_grad()
    def evaluate(self, batch_size: int = 16, front_only: bool = False,
                 front_tokens: int | None = None) -> dict[str, float]:
        """Every held-out key-horizon (evenly resampled): recon MSE and reward Pearson r over all held-out frames.

        Masks are the training masks from a fixed seed, or with ``front_only`` the control setting (each frame on
        its own, the whole front view visible, the other views hidden: what the world model sees through
        ``encode_front``), or with ``front_tokens=k`` k tube positions of the front view visible in every frame of
        the key-horizon and the other views hidden. ``recon_mse_per_view`` is the MSE of each view (front, left,
        right, wrist).
        """
        self.model.eval()
        picks = self.held_data.every_horizon()
        gen = torch.Generator().manual_seed(12345)
        recon, per_view, preds, trues, tasks = [], [], [], [], []
        for s in range(0, len(picks), batch_size):
            batch = self.held_data.gather(picks[s:s + batch_size])
            images, rewards, keep = torch.from_numpy(batch.images), torch.from_numpy(batch.rewards), None
            if front_only:
                images, rewards, keep = control_setting(images, rewards, self.model.views, self.model.tokens)
            elif front_tokens is not None:
                keep = front_tokens_keep(len(images), images.shape[1], self.model.views, self.model.tokens,
                                         front_tokens, generator=gen)
            out = self.model(images, rewards, keep=keep, generator=gen)
            recon.append(out["recon_loss"].item() * len(batch.images))
            per_view.append(((out["pred"] - out["target"]) ** 2).mean(dim=(1, 3, 4, 5)).sum(0)
                            * (len(batch.images) / len(images)))
            preds.append(out["reward_pred"].numpy().ravel())
            trues.append(batch.rewards.ravel())
            tasks += [self.held_data.episodes[i].task for i in batch.episodes for _ in range(batch.frames.shape[1])]
        preds, trues, tasks = np.concatenate(preds), np.concatenate(trues), np.array(tasks)
        per_task = {t: pearson(preds[tasks == t], trues[tasks == t]) for t in sorted(set(tasks.tolist()))}
        masks = "front_only" if front_only else f"front_tokens_{front_tokens}" if front_tokens else "training"
        return {"step": self.step, "masks": masks,
                "held_out_key_horizons": len(picks), "held_out_frames": int(trues.size),
                "recon_mse": float(sum(recon) / len(picks)),
                "recon_mse_per_view": [round(float(x), 4) for x in (sum(per_view) / len(picks))],
                "reward_pearson_r": pearson(preds, trues),
                "reward_pearson_r_per_task": per_task, "reward_mae": float(np.abs(preds - trues).mean()),
                "reward_source": self.reward_source_used}

    @torch.no_grad()
    def mean_image_baseline(self, stride: int = 5) -> dict:
        """What the reconstruction MSE would be without looking at the input: each task's mean training image (every
        ``stride``-th frame, per view) scored on the frames ``evaluate`` uses. Context for eval.json's numbers."""
        views = self.model.views
        mean = {}
        for task in sorted({ep.task for ep in self.train_data.episodes}):
            frames = np.concatenate([ep.images[::stride, :views] for ep in self.train_data.episodes
                                     if ep.task == task])
            mean[task] = self.model.normalise(torch.from_numpy(frames)).mean(0)  # (V, 3, H, W)
        errors = []
        for i, f in self.held_data.every_horizon():
            ep = self.held_data.episodes[i]  # every held-out task also trains (split_holdout works per task)
            x = self.model.normalise(torch.from_numpy(ep.images[f, :views]))  # (T, V, 3, H, W)
            errors.append(((x - mean[ep.task]) ** 2).mean(dim=(0, 2, 3, 4)))
        per_view = torch.stack(errors).mean(0)
        return {"recon_mse": round(float(per_view.mean()), 4),
                "recon_mse_per_view": [round(float(v), 4) for v in per_view]}

    @torch.no_grad()
    def write_grid(self, path: Path, samples: int = 3) -> Path:
        """PNG: for ``samples`` held-out key-horizons (last frame), rows: masked input (training mask; hidden tokens
        dimmed) / its reconstruction / reconstruction from the front view alone (control setting) / target;
        columns: the four views."""
        import cv2  # noqa: PLC0415

        self.model.eval()
        picks = self.held_data.every_horizon()
        chosen = [picks[i] for i in np.linspace(0, len(picks) - 1, samples).round().astype(int)]
        batch = self.held_data.gather(chosen)
        out = self.model(torch.from_numpy(batch.images), generator=torch.Generator().manual_seed(12345))
        t = batch.images.shape[1] - 1
        target = batch.images[:, t]  # (S, V, H, W, 3)
        recon = self.model.denormalise(out["pred"][:, t]).numpy()
        last = torch.from_numpy(batch.images[:, t:t + 1])
        last, _, keep_front = control_setting(last, None, self.model.views, self.model.tokens)
        front = self.model(last, keep=keep_front)
        front_recon = self.model.denormalise(front["pred"][:, 0]).numpy()
        keep = out["keep"][:, t].numpy()  # (S, V, N)
        side, res = self.model.side, self.cfg.resolution
        cell = res // side
        masked = (target // 4 + 40).astype(np.uint8)  # hidden tokens shown dimmed
        for s in range(len(target)):
            for v in range(keep.shape[1]):
                for n in np.flatnonzero(keep[s, v]):
                    r, c = divmod(n, side)
                    masked[s, v, r * cell:(r + 1) * cell, c * cell:(c + 1) * cell] = \
                        target[s, v, r * cell:(r + 1) * cell, c * cell:(c + 1) * cell]
        rows = []
        for s in range(len(target)):
            for name, imgs in (("masked", masked), ("recon", recon), ("front-only", front_recon), ("target", target)):
                views = [imgs[s, v] for v in range(imgs.shape[1])]
                rows.append(np.concatenate(views + [np.zeros_like(views[0])] * (4 - len(views)), axis=1))
        grid = np.concatenate(rows, axis=0)
        grid = cv2.resize(grid, None, fx=3, fy=3, interpolation=cv2.INTER_NEAREST)
        for i, name in enumerate(["masked", "recon", "recon from front view", "target"] * len(target)):
            cv2.putText(grid, name, (4, i * res * 3 + 14), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 0), 1)
        for v, name in enumerate(VIEW_NAMES[: keep.shape[1]]):  # which column is which camera, on every sample
            for s in range(len(target)):
                cv2.putText(grid, name, (v * res * 3 + 4, (4 * s + 1) * res * 3 - 6), cv2.FONT_HERSHEY_SIMPLEX,
                            0.45, (0, 255, 255), 1)
        path.parent.mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(path), cv2.cvtColor(grid, cv2.COLOR_RGB2BGR))
        return path

    # -- the loop --
    def train(self, steps: int, progress: bool = True) -> dict:
        """Train until ``self.step == steps``; returns the final held-out evaluation."""
        from torch.utils.tensorboard import SummaryWriter  # noqa: PLC0415
        from tqdm import tqdm  # noqa: PLC0415

        cfg = self.cfg
        (self.run_dir / "config.json").write_text(json.dumps(dataclasses.asdict(cfg), indent=2))
        writer = SummaryWriter(str(self.run_dir / "tb"), purge_step=self.step)
        bar = tqdm(total=steps, initial=self.step, desc="pretrain KMV-MAE", unit="step", disable=not progress,
                   dynamic_ncols=True)
        t0, s0 = time.perf_counter(), self.step
        try:
            while self.step < steps:
                stats = self.train_step()
                bar.update(1)
                if self.step % cfg.log_every == 0 or self.step == steps:
                    rate = (self.step - s0) * cfg.batch_size / max(1e-9, time.perf_counter() - t0)
                    stats["samples_per_s"] = rate
                    for k, v in stats.items():
                        writer.add_scalar(f"train/{k}", v, self.step)
                    bar.set_postfix(loss=f"{stats['loss']:.3f}", rec=f"{stats['recon_loss']:.3f}",
                                    rew=f"{stats['reward_loss']:.4f}")
                if self.step % cfg.image_every == 0 and self.step < steps:  # the final one comes from report()
                    self.write_grid(self.run_dir / "images" / f"step_{self.step:06d}.png")
                    result = self.evaluate()
                    for k in ("recon_mse", "reward_pearson_r", "reward_mae"):
                        writer.add_scalar(f"eval/{k}", result[k], self.step)
                    (self.run_dir / "eval.json").write_text(json.dumps(result, indent=2))
                if self.step % cfg.checkpoint_every == 0 or self.step == steps:
                    self.save()
        finally:
            bar.close()
            writer.close()
        result = self.report()
        result["train_samples_per_s"] = (self.step - s0) * cfg.batch_size / max(1e-9, time.perf_counter() - t0)
        (self.run_dir / "eval.json").write_text(json.dumps(result, indent=2))
        return result

    def report(self) -> dict:
        """Held-out evaluation with training masks and front-only masks, and the PNG grid of the current step."""
        result = self.evaluate()
        result["front_only"] = {k: v for k, v in self.evaluate(front_only=True).items() if k != "reward_source"}
        if self.model.views > 1:
            # Does the model use more of the front view when it gets it? (It should reconstruct better, not worse.)
            n = self.model.tokens
            counts = sorted({k for k in (1, 2, 4, n // 2, n) if 1 <= k <= n})
            result["front_visible_tokens_mse"] = {
                str(k): round(self.evaluate(front_tokens=k)["recon_mse"], 4) for k in counts}
        result["baseline_per_task_mean_image"] = self.mean_image_baseline()
        result["grid_png"] = str(self.write_grid(self.run_dir / "images" / f"step_{self.step:06d}.png"))
        (self.run_dir / "eval.json").write_text(json.dumps(result, indent=2))
        return result


def build_pretrainer(cfg: SenseConfig, demo_dirs: list[str], tasks: list[str], run_dir) -> KMVMAEPretrainer:
    demos = load_demos(demo_dirs, tasks)
    rewards, source_note = label_rewards(demos, cfg.reward_source)
    train, held = split_holdout(demos, cfg.holdout_episodes)
    train_r, held_r = split_holdout(rewards, cfg.holdout_episodes)
    return KMVMAEPretrainer(cfg, run_dir, train, train_r, held, held_r, reward_source_used=source_note)


def load_pretrained(run_dir: str | os.PathLike) -> KMVMAE:
    """The KMV-MAE of a pretraining run, in eval mode, for ``encode_front`` in the world model."""
    ckpt = torch.load(Path(run_dir) / CHECKPOINT, map_location="cpu", weights_only=False)
    model = KMVMAE(from_dict(SenseConfig, ckpt["config"], where=str(run_dir)))
    model.load_state_dict(ckpt["model"])
    return model.eval()
