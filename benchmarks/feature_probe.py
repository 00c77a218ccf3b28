"""Linear probe: do the frozen front-view features encode where the objects are?

Ridge regression (NumPy) from flattened per-frame inputs to task-state coordinates (default: the phone's and the
base's x, y from ``Episode.state_names``; the gripper's x, y as a control the robot itself moves), trained on the
first ``--train-episodes`` demos and scored on the rest by held-out R^2 per coordinate. Inputs compared:

    mae      the frozen KMV-MAE front features of ``--mae-run`` (FrontEncoder, (tokens, D) flattened)
    random   a randomly initialised KMV-MAE (``random:<seed>``), same shape -- what the pretraining adds
    pixels   the front image block-averaged to ``--pixels`` x ``--pixels`` x 3, in [0, 1] -- what is in the image

    rssm     with ``--agent-run``: the RSSM posterior features (deter + stoch) the world-model agent's actor reads,
             the run's world model fed each demo's frames (the run's own encoder) and actions, latent as its mode
             (as the policy acts in evaluation); ``wm_embed``: the world model's input embedding of the same frames

Two frame sets: ``t0`` (each demo's first frame: where the policy must reach from) and ``all`` (every frame).

``--view NAME`` probes another camera's tokens (KMV-MAE ``encode_view``: that view alone, its own view embedding,
the others masked; the pixel baseline from the same view) -- what a policy reading that camera could find, not
what the front-camera policy reads. ``--offset OBJ`` predicts instead where the gripper is relative to OBJ
(``OBJ - gripper`` in the front camera's frame: ``right`` and ``up`` in the image plane, ``depth`` along its optical
axis, which one view shows only through size and perspective), adds a third frame set ``near`` (the frames with the
gripper within 10 cm of OBJ, where a grasp is decided) and the held-out RMSE in cm beside R^2 (the JSON's
``rmse_cm``; ``mean_rmse_cm`` is the training mean's, the floor to beat). ``--demos`` must be at the encoder's
resolution. Beside other jobs set OMP_NUM_THREADS=1 (2026-12-25, three other jobs running: the 96 px offset probe
with BLAS on both cores took 1,453 s, the 64 px one with one BLAS thread 130 s).
Each input column is z-scored on the training split; ridge alpha is picked per (input, target) by 5-fold CV
grouped by episode on the training split (our choice: a log grid 1e-3..1e5 times the number of columns).
Run:  python benchmarks/feature_probe.py [--demos runs/pob/demos] [--mae-run runs/pob/kmv_mae] [--agent-run DIR]
Last line: JSON {frames: {input: {target: heldout_r2}}, ...}; a target constant on the test frames (the gripper
at t=0) has no R^2 (nan in the table, null in the JSON).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

DEFAULT_TARGETS = ("phone.x", "phone.y", "base.x", "base.y", "gripper.x", "gripper.y")
CAMERA_AXES = ("right", "up", "depth")
NEAR_M = 0.10
ALPHA_GRID = np.logspace(-3, 5, 17)  # times the number of input columns


def ridge_fit_predict(x_train: np.ndarray, y_train: np.ndarray, x_test: np.ndarray, alphas: np.ndarray) -> np.ndarray:
    """(n, d), (n, k), (m, d), (a,) -> (a, m, k) predictions, one per alpha (inputs already standardised)."""
    x_mean, y_mean = x_train.mean(0), y_train.mean(0)
    u, s, vt = np.linalg.svd(x_train - x_mean, full_matrices=False)
    uty = u.T @ (y_train - y_mean)  # (r, k)
    proj = (x_test - x_mean) @ vt.T  # (m, r)
    shrink = s[None, :] / (s[None, :] ** 2 + alphas[:, None])  # (a, r)
    return np.einsum("mr,ar,rk->amk", proj, shrink, uty) + y_mean


def r2(y_true: np.ndarray, y_pred: np.ndarray) -> np.ndarray:
    """(..., m, k) -> (..., k): 1 - SSE / SS about the test mean; NaN where the target is constant (std < 1 mm)."""
    sse = ((y_true - y_pred) ** 2).sum(-2)
    sst = ((y_true - y_true.mean(0)) ** 2).sum(0)
    return np.where(y_true.std(0) < 1e-3, np.nan, 1.0 - sse / np.maximum(sst, 1e-12))


def probe(x: np.ndarray, y: np.ndarray, groups: np.ndarray, train_mask: np.ndarray, folds: int = 5) -> dict:
    """Held-out R^2 per target column and the CV-chosen alpha, for inputs x (n, d) and targets y (n, k)."""
    mu, sd = x[train_mask].mean(0), x[train_mask].std(0) + 1e-6
    xs = (x - mu) / sd
    alphas = ALPHA_GRID * x.shape[1]
    train_groups = np.unique(groups[train_mask])
    fold_of = {g: i % folds for i, g in enumerate(train_groups)}
    cv_sse = np.zeros((len(alphas), y.shape[1]))
    for f in range(folds):
        fit = train_mask & np.array([fold_of.get(g, -1) != f for g in groups])
        val = train_mask & ~fit
        pred = ridge_fit_predict(xs[fit], y[fit], xs[val], alphas)
        cv_sse += ((pred - y[val]) ** 2).sum(1)
    best = cv_sse.argmin(0)  # (k,) alpha index per target
    pred = ridge_fit_predict(xs[train_mask], y[train_mask], xs[~train_mask], alphas)
    scores = r2(y[~train_mask], pred)  # (a, k)
    k = np.arange(y.shape[1])
    err = pred[best, :, k].T - y[~train_mask]  # (m, k) at each target's alpha
    return {"r2": scores[best, k], "alpha": alphas[best], "rmse": np.sqrt((err ** 2).mean(0)),
            "mean_rmse": np.sqrt(((y[train_mask].mean(0) - y[~train_mask]) ** 2).mean(0))}


def view_features(enc, images: np.ndarray, view: int, batch: int = 64) -> np.ndarray:
    """(n, H, W, 3) uint8 of camera ``view`` -> (n, N, D) tokens of that view alone (the policy's path for view 0)."""
    import torch

    if view == 0:
        return enc(images)
    out = []
    with torch.inference_mode():
        for i in range(0, len(images), batch):
            out.append(enc.model.encode_view(torch.from_numpy(np.ascontiguousarray(images[i:i + batch])), view).numpy())
    return np.concatenate(out)


def camera_axes(eye, target) -> np.ndarray:
    """(3, 3) rows: a camera's right, up and forward (depth) unit vectors in the world frame (z up)."""
    fwd = np.asarray(target, float) - np.asarray(eye, float)
    fwd /= np.linalg.norm(fwd)
    right = np.cross(fwd, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    return np.stack([right, np.cross(right, fwd), fwd])


def offset_targets(ep, obj: str, axes: np.ndarray) -> np.ndarray:
    """(T, 3) ``obj - gripper`` in the camera axes ``axes`` (rows right, up, depth), metres."""
    world = np.stack([ep.state_column(f"{obj}.{c}") - ep.state_column(f"gripper.{c}") for c in "xyz"], 1)
    return world @ axes.T


def pixel_inputs(front: np.ndarray, side: int) -> np.ndarray:
    """(n, H, W, 3) uint8 -> (n, side*side*3) block means in [0, 1]."""
    n, h, w, _ = front.shape
    if h % side or w % side:
        raise ValueError(f"--pixels: {side} must divide the image size {h}x{w}")
    blocks = front.reshape(n, side, h // side, side, w // side, 3).astype(np.float32) / 255.0
    return blocks.mean((2, 4)).reshape(n, -1)


def agent_inputs(run_dir: str, store, front: np.ndarray, groups: np.ndarray) -> dict[str, np.ndarray]:
    """{"wm_embed": (n, E), "rssm": (n, F)} for every demo frame: the run's world model observing each demo from its
    first frame, fed the demo's actions as the replay serves them (policy units, zeros at the start)."""
    import torch

    from robohorizon_nodes.act.learner import Learner
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.data.action_space import to_policy
    from robohorizon_nodes.plan.rssm import embed_observation
    from robohorizon_nodes.results.run_dirs import read_run
    from robohorizon_nodes.sense.front_encoder import FrontEncoder

    info = read_run(run_dir)
    if info.agent != "dreamer":
        raise ValueError(f"--agent-run: {run_dir} trained agent {info.agent!r}; only a world-model run has an RSSM")
    if info.train_cfg.policy_views != ("front",):
        raise ValueError(f"--agent-run: {run_dir} reads {list(info.train_cfg.policy_views)}; this probe feeds its "
                         f"world model front-camera features only")
    wm = Learner.load(info.checkpoint).world_model
    feat = FrontEncoder.from_spec(info.mae)(front)
    max_delta_m = load_section("sim", preset="cpu").max_delta_m
    embeds, rssm = [], []
    with torch.no_grad():
        for i in range(len(store)):
            rows = np.flatnonzero(groups == i)
            action = np.zeros((len(rows), 4), np.float32)
            action[1:] = to_policy(store.load(i, with_images=False).action[:-1], max_delta_m)
            embed = embed_observation(wm.encoder, torch.as_tensor(feat[rows]), None)
            state, feats = wm.rssm.initial(1), []
            for t in range(len(rows)):
                state, _ = wm.rssm.obs_step(state, torch.as_tensor(action[t])[None], embed[t][None], None, False)
                feats.append(wm.rssm.features(state)[0])
            embeds.append(embed.numpy())
            rssm.append(torch.stack(feats).numpy())
    return {"wm_embed": np.concatenate(embeds).astype(np.float64), "rssm": np.concatenate(rssm).astype(np.float64)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--demos", default="runs/pob/demos", help="EpisodeStore of demos (read only)")
    ap.add_argument("--mae-run", default="runs/pob/kmv_mae", help="KMV-MAE pretraining run directory")
    ap.add_argument("--agent-run", default=None,
                    help="a world-model run (robohorizon train --agent dreamer): also probe its RSSM features")
    ap.add_argument("--random-seed", type=int, default=0, help="seed of the randomly initialised KMV-MAE baseline")
    ap.add_argument("--pixels", type=int, default=16, help="side of the block-averaged pixel baseline")
    ap.add_argument("--train-episodes", type=int, default=40, help="first N episodes train, the rest test")
    ap.add_argument("--targets", nargs="+", default=list(DEFAULT_TARGETS), help="state_names columns to predict")
    ap.add_argument("--view", default="front", choices=("front", "left_shoulder", "right_shoulder", "wrist"),
                    help="camera whose tokens are probed (default front: the policy's)")
    ap.add_argument("--offset", default=None, metavar="OBJ",
                    help="predict OBJ - gripper in the front camera's right / up / depth axes instead of --targets")
    ap.add_argument("--threads", type=int, default=1, help="torch threads for the encoders")
    a = ap.parse_args()
    if a.agent_run and a.view != "front":
        ap.error("--agent-run rolls the world model over the front view; it cannot be combined with --view")

    import torch

    torch.set_num_threads(a.threads)
    from robohorizon_nodes.data.episode import VIEW_NAMES
    from robohorizon_nodes.data.episode_store import EpisodeStore
    from robohorizon_nodes.sense.front_encoder import FrontEncoder
    from robohorizon_nodes.sense.kmv_mae import KMVMAE

    t0 = time.time()
    store = EpisodeStore(a.demos, create=False)
    if not 0 < a.train_episodes < len(store):
        raise ValueError(f"--train-episodes: need 0 < N < {len(store)} episodes, got {a.train_episodes}")
    fronts, states, groups, steps = [], [], [], []
    if a.offset:
        from robohorizon_nodes.config import load_section

        cam = load_section("sim", preset="cpu").front_camera
        axes = camera_axes(cam.eye_m, cam.target_m)
        a.targets = [f"{a.offset}-gripper.{c}" for c in CAMERA_AXES]
    for i in range(len(store)):
        ep = store.load(i)
        fronts.append(ep.images[:, ep.view_names.index(a.view)])
        states.append(offset_targets(ep, a.offset, axes) if a.offset
                      else np.stack([ep.state_column(name) for name in a.targets], 1))
        groups.append(np.full(len(ep), i))
        steps.append(np.arange(len(ep)))
    front, y = np.concatenate(fronts), np.concatenate(states).astype(np.float64)
    groups, steps = np.concatenate(groups), np.concatenate(steps)
    train_mask = groups < a.train_episodes
    print(f"{len(store)} episodes, {len(front)} frames, train {a.train_episodes} episodes "
          f"({train_mask.sum()} frames) ({time.time() - t0:.0f}s)", flush=True)

    inputs = {}
    trained = FrontEncoder.from_spec(a.mae_run)
    torch.manual_seed(a.random_seed)      # the random baseline has the trained encoder's sizes and resolution
    view = list(VIEW_NAMES).index(a.view)
    for name, enc in (("mae", trained), ("random", FrontEncoder(KMVMAE(trained.sense_cfg), f"random:{a.random_seed}"))):
        inputs[name] = view_features(enc, front, view).reshape(len(front), -1).astype(np.float64)
        print(f"encoded {name} {enc.feat_shape} from the {a.view} view ({time.time() - t0:.0f}s)", flush=True)
    inputs[f"pixels{a.pixels}"] = pixel_inputs(front, a.pixels).astype(np.float64)
    if a.agent_run:
        inputs.update(agent_inputs(a.agent_run, store, front, groups))
        print(f"rolled the world model of {a.agent_run} over the demos ({time.time() - t0:.0f}s)", flush=True)

    t0_mask = steps == 0
    print("t=0 spread across episodes (std): "
          + ", ".join(f"{n} {s:.3f} m" for n, s in zip(a.targets, y[t0_mask].std(0))))
    result: dict = {}
    frame_sets = [("t0", t0_mask), ("all", np.ones(len(front), bool))]
    if a.offset:
        frame_sets.append(("near", np.linalg.norm(y, axis=1) < NEAR_M))
        result["rmse_cm"], result["mean_rmse_cm"] = {}, {}
    for frames, mask in frame_sets:
        result[frames] = {}
        print(f"\nheld-out R^2{' | RMSE cm' if a.offset else ''}, frames={frames} "
              f"(train {int((mask & train_mask).sum())}, test {int((mask & ~train_mask).sum())})")
        print(f"{'input':>10} {'dims':>5} " + " ".join(f"{n:>10}" for n in a.targets))
        for name, x in inputs.items():
            out = probe(x[mask], y[mask], groups[mask], train_mask[mask])
            result[frames][name] = {n: None if np.isnan(v) else round(float(v), 3)
                                    for n, v in zip(a.targets, out["r2"])}
            line = f"{name:>10} {x.shape[1]:>5} " + " ".join(f"{v:>10.3f}" for v in out["r2"])
            if a.offset:
                result["rmse_cm"].setdefault(frames, {})[name] = [round(100 * float(v), 2) for v in out["rmse"]]
                result["mean_rmse_cm"][frames] = [round(100 * float(v), 2) for v in out["mean_rmse"]]
                line += " | " + " ".join(f"{100 * v:>6.2f}" for v in out["rmse"])
            print(line, flush=True)
        if a.offset:
            print(f"{'mean only':>16} " + " " * 11 * len(a.targets) + " | "
                  + " ".join(f"{v:>6.2f}" for v in result["mean_rmse_cm"][frames]))
    result["elapsed_s"] = round(time.time() - t0, 1)
    print(json.dumps(result))


if __name__ == "__main__":
    main()
