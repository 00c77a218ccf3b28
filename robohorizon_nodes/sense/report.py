"""Held-out evaluation of a KMV-MAE pretraining run, its eval.json and its PNG grids (paper §3.3).

    report = PretrainReport(trainer)      # trainer: sense.pretrain.KMVMAEPretrainer
    report.evaluate()                     # recon MSE (overall, per view), reward Pearson r on the held-out demos
    report.report()                       # + front-only masks, visible-token sweep, mean-image baseline, PNG grid

RUN_DIR/images/step_XXXXXX.png: held-out key-horizons, rows masked input / reconstruction / reconstruction from the
front view alone / target, columns the four views. RUN_DIR/eval.json: the latest report.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from robohorizon_nodes.data.episode import VIEW_NAMES
from robohorizon_nodes.sense.masking import control_setting, front_tokens_keep


def pearson(a: np.ndarray, b: np.ndarray) -> float:
    a, b = np.asarray(a, np.float64).ravel(), np.asarray(b, np.float64).ravel()
    if a.std() == 0 or b.std() == 0:
        return float("nan")
    return float(np.corrcoef(a, b)[0, 1])


class PretrainReport:
    """Evaluation and drawing for one :class:`~robohorizon_nodes.sense.pretrain.KMVMAEPretrainer` (read only: its
    model, held-out and training samplers, step and run directory)."""

    def __init__(self, trainer):
        self.trainer = trainer

    model = property(lambda self: self.trainer.model)
    cfg = property(lambda self: self.trainer.cfg)
    step = property(lambda self: self.trainer.step)
    run_dir = property(lambda self: self.trainer.run_dir)
    train_data = property(lambda self: self.trainer.train_data)
    held_data = property(lambda self: self.trainer.held_data)
    reward_source_used = property(lambda self: self.trainer.reward_source_used)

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
            preds.append(out["reward_pred"].cpu().numpy().ravel())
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
        per_view = torch.stack(errors).mean(0).cpu()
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
        recon = self.model.denormalise(out["pred"][:, t]).cpu().numpy()
        last = torch.from_numpy(batch.images[:, t:t + 1])
        last, _, keep_front = control_setting(last, None, self.model.views, self.model.tokens)
        front = self.model(last, keep=keep_front)
        front_recon = self.model.denormalise(front["pred"][:, 0]).cpu().numpy()
        keep = out["keep"][:, t].cpu().numpy()  # (S, V, N)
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

    def periodic(self) -> dict:
        """The grid of the current step and the held-out evaluation (training masks), written to eval.json."""
        self.write_grid(self.run_dir / "images" / f"step_{self.step:06d}.png")
        result = self.evaluate()
        (self.run_dir / "eval.json").write_text(json.dumps(result, indent=2))
        return result

    def report(self, **extra) -> dict:
        """Held-out evaluation with training masks and front-only masks, and the PNG grid of the current step;
        ``extra`` (e.g. the training rate) is added before eval.json is written."""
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
        result.update(extra)
        (self.run_dir / "eval.json").write_text(json.dumps(result, indent=2))
        return result


