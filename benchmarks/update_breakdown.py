"""Where one learner update's time goes: the world model's loss and step, the actor's observation pass, the
imagination (actor + critic losses), the BC term, and the actor-critic backward and steps, measured side by side
for each agent setting given (default: MV-MWM's settings at the cpu preset, and run.sh's arm), each in its own
child process on one thread.

Each phase is timed by wrapping the function the learner calls for it (``WorldModel.loss``, ``Learner._step`` for
the world model's backward and Adam step, not counting its calls inside the actor-critic step, ``observed``,
``Behavior.losses``, ``bc_loss``, ``Learner._actor_critic_step``, whose backward also carries the BC term's); what is
left of the update (batch conversion, metrics) is ``other``. Synthetic batch
as in benchmarks/learner_speed.py (16 x 50, 16 tokens x 128, key-horizons of 30 steps so every start imagines the
cap of 15 steps, a quarter of the rows demos). The figures are the median over the timed updates; on a machine
shared with other jobs they are slower, the shares less so.

Run:  python benchmarks/update_breakdown.py                       # both settings, 5 timed updates each
      python benchmarks/update_breakdown.py --updates 10 --arm runsh
Last line: JSON {arms: {name: {phase_ms, phase_share, update_ms}}, imagination_share_<arm>}.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import statistics
import subprocess
import sys
import time

# run.sh's AGENT_SETS (launch_scripts/run.sh), the one-cycle length left at its default: timing does not depend on it
ARMS = {
    "mvmwm": {},
    "runsh": {"bc_truncated_nll": False, "feat_standardize": True, "actor_obs": True, "bc_scale": 1000.0,
              "actor_state": False, "actor_cycle_updates": 1000},
}
PHASES = ("wm_loss", "wm_step", "actor_obs", "imagination", "bc_term", "actor_critic_step", "other")


def _timed(fn, totals: dict, name: str, unless_inside: str | None = None):
    """``fn`` adding its wall time to ``totals[name]``; not while the phase ``unless_inside`` runs (its own time
    already holds it), and marking itself as running meanwhile."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        if unless_inside is not None and totals.get(f"running:{unless_inside}"):
            return fn(*args, **kwargs)
        totals[f"running:{name}"] = True
        t0 = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            totals[name] = totals.get(name, 0.0) + time.perf_counter() - t0
            totals[f"running:{name}"] = False
    return wrapper


def measure(arm: str, updates: int, threads: int) -> dict:
    import torch

    import robohorizon_nodes.act.learner as learner_mod
    from benchmarks.learner_speed import synthetic_batch
    from robohorizon_nodes.config import load_section

    torch.set_num_threads(threads)
    cfg = load_section("agent", preset="cpu", overrides={"horizon_cap": 15, **ARMS[arm]})
    data = synthetic_batch(cfg.batch_size, cfg.seq_len, 16, 128)
    totals: dict[str, float] = {}
    learner_mod.observed = _timed(learner_mod.observed, totals, "actor_obs")
    learner_mod.bc_loss = _timed(learner_mod.bc_loss, totals, "bc_term")
    learner = learner_mod.Learner(cfg, (16, 128), seed=0)
    learner.world_model.loss = _timed(learner.world_model.loss, totals, "wm_loss")
    # _step is the world model's backward and step, and inside _actor_critic_step the actor's and critic's too
    learner._step = _timed(learner._step, totals, "wm_step", unless_inside="actor_critic_step")
    learner.behavior.losses = _timed(learner.behavior.losses, totals, "imagination")
    learner._actor_critic_step = _timed(learner._actor_critic_step, totals, "actor_critic_step")
    learner.update(data)                                        # warm-up: allocator, first kernels
    per_update: list[dict[str, float]] = []
    for _ in range(updates):
        for p in PHASES:
            totals.pop(p, None)
        t0 = time.perf_counter()
        metrics = learner.update(data)
        wall = time.perf_counter() - t0
        row = {p: totals.get(p, 0.0) for p in PHASES if p != "other"}
        row["other"] = max(0.0, wall - sum(row.values()))
        row["update"] = wall
        per_update.append(row)
    med = {k: statistics.median(r[k] for r in per_update) for k in (*PHASES, "update")}
    return {"arm": arm, "settings": ARMS[arm], "threads": threads, "updates": updates,
            "batch": [cfg.batch_size, cfg.seq_len], "horizon_cap": cfg.horizon_cap,
            "imag_starts": int(metrics["imag_starts"]), "skipped": metrics["skipped_updates"],
            "update_ms": round(1000 * med["update"], 1),
            "phase_ms": {p: round(1000 * med[p], 1) for p in PHASES},
            "phase_share": {p: round(med[p] / med["update"], 3) for p in PHASES}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--arm", nargs="*", default=list(ARMS), choices=list(ARMS),
                    help="agent settings to measure: mvmwm (the dataclass defaults at the cpu preset), runsh "
                         "(launch_scripts/run.sh's AGENT_SETS)")
    ap.add_argument("--updates", type=int, default=5, help="timed updates per setting (after one warm-up)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads in each child (the trainers use 1)")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.updates < 1:
        ap.error("--updates must be at least 1")
    if args.child:
        print(json.dumps(measure(args.arm[0], args.updates, args.threads)))
        return
    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    env = dict(os.environ, PYTHONPATH=root + os.pathsep + os.environ.get("PYTHONPATH", ""))
    arms = {}
    for arm in args.arm:
        out = subprocess.run([sys.executable, os.path.abspath(__file__), "--child", "--arm", arm, "--updates",
                              str(args.updates), "--threads", str(args.threads)],
                             capture_output=True, text=True, env=env, cwd=root)
        if out.returncode:
            raise SystemExit(f"{arm} failed:\n{out.stderr}")
        cell = json.loads(out.stdout.strip().splitlines()[-1])
        arms[arm] = cell
        print(f"{arm}: {cell['update_ms']:.0f} ms an update (median of {cell['updates']}, {cell['threads']} thread, "
              f"{cell['imag_starts']} imagination starts x {cell['horizon_cap']} steps)")
        for p in PHASES:
            print(f"  {p:18s} {cell['phase_ms'][p]:8.1f} ms  {100 * cell['phase_share'][p]:5.1f}%")
    if len(arms) == 2:
        a, b = arms.values()
        print(f"{b['arm']} / {a['arm']} update time: {b['update_ms'] / a['update_ms']:.2f}")
    summary = {"arms": arms}
    for arm, cell in arms.items():
        summary[f"imagination_share_{arm}"] = round(cell["phase_share"]["imagination"]
                                                     + cell["phase_share"]["actor_critic_step"], 3)
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
