"""Draw how well runs fit the expert over their updates: the BC term's NLL (``bc_loss`` in each run's metrics.jsonl,
a window mean) against the update count, with each run's 50-episode evaluations marked (their success rates in the legend).

    python benchmarks/bc_fit_curves.py runs/pob/bca_s0 runs/pob/bcx_s0 runs/pob/cyc_s0 \\
        --label "BC alone" --label "joint, actor_lr 1e-4" --label "joint, one-cycle" \\
        --evals eval_u1000.json,eval_u1500.json --out docs/images/bc_fit_curves.png

Both kinds of run log ``bc_loss`` (act/bc_agent.py: the expert action's NLL under the BC actor; act/learner.py: the
same under the joint actor), so their fits read on one axis; the NLL's floor with the actors' minimum std 0.1 is
-5.5 over the 4 action dimensions. ``--evals`` names evaluation files to look for in each run directory beside
its eval.json (their ``updates`` place them). Prints one line per run and ends with one JSON line
{label: {"nll": {update: nll}, "success": {update: rate}}}.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

CHECKPOINTS = (250, 500, 750, 1000, 1500, 2000, 2500)


def read_fit(run: Path, window: int) -> list[tuple[int, float]]:
    """(update, mean bc_loss over the progress rows of the last ``window`` updates) at every progress row."""
    rows = []
    for line in (run / "metrics.jsonl").read_text().splitlines():
        row = json.loads(line)
        if row.get("kind") == "progress" and "bc_loss" in row:
            rows.append((int(row["updates"]), float(row["bc_loss"])))
    rows.sort()
    out = []
    for i, (update, _) in enumerate(rows):
        near = [loss for u, loss in rows[max(0, i - 200):i + 1] if update - window < u <= update]
        out.append((update, sum(near) / len(near)))
    return out


def read_evals(run: Path, names: list[str]) -> dict[int, float]:
    """update -> success rate of every 50-episode evaluation found (eval.json and the ``names``)."""
    found = {}
    for name in ["eval.json", *names]:
        path = run / name
        if path.is_file():
            ev = json.loads(path.read_text())
            updates = ev.get("updates") or ev.get("learner_updates")
            if updates is not None and int(ev.get("episodes", 0)) >= 50:
                found[int(updates)] = float(ev["success_rate"])
    return found


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("runs", type=Path, nargs="+", help="run directories with a metrics.jsonl")
    ap.add_argument("--label", action="append", default=[], help="one per run, in order (default: the directory)")
    ap.add_argument("--evals", default="", help="comma-separated evaluation file names to look for in each run")
    ap.add_argument("--window", type=int, default=50, help="updates averaged into each point (default 50)")
    ap.add_argument("--out", type=Path, required=True, help="the PNG to write")
    args = ap.parse_args()
    if args.label and len(args.label) != len(args.runs):
        print(f"bc_fit_curves: {len(args.label)} labels for {len(args.runs)} runs", file=sys.stderr)
        return 2
    labels = args.label or [run.name for run in args.runs]
    names = [n for n in args.evals.split(",") if n]
    curves = {}
    for run, label in zip(args.runs, labels):
        try:
            curves[label] = (read_fit(run, args.window), read_evals(run, names))
        except (OSError, ValueError) as exc:
            print(f"bc_fit_curves: {run}: {exc}", file=sys.stderr)
            return 2
        if not curves[label][0]:
            print(f"bc_fit_curves: {run}: no bc_loss in its metrics.jsonl", file=sys.stderr)
            return 2
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, ax = plt.subplots(figsize=(10, 5.5))
    summary = {}
    for i, (label, (fit, evals)) in enumerate(curves.items()):
        color = f"C{i % 10}"
        rates = ", ".join(f"{100 * r:.0f}% at {u}" for u, r in sorted(evals.items()))
        ax.plot([u for u, _ in fit], [v for _, v in fit], color=color, lw=1.4,
                label=f"{label}: {rates}" if rates else label)   # the success rates in the legend: dots overlap
        at = {}
        for update in CHECKPOINTS:
            before = [v for u, v in fit if u <= update]
            if before and fit[-1][0] >= update:
                at[update] = round(before[-1], 2)
        for update in evals:
            nll = [v for u, v in fit if u <= update]
            if nll:
                ax.plot([update], [nll[-1]], "o", color=color)
        summary[label] = {"nll": at, "success": {u: r for u, r in sorted(evals.items())}}
        print(f"{label}: NLL " + ", ".join(f"{u}: {v}" for u, v in at.items()) +
              " | success " + ", ".join(f"{u}: {100 * r:.0f}%" for u, r in sorted(evals.items())))
    ax.axhline(-5.54, color="grey", ls=":", lw=1)
    ax.text(ax.get_xlim()[0], -5.45, " floor at std 0.1", color="grey", fontsize=8)
    ax.set_xlabel("updates (demo-only)")
    ax.set_ylabel(f"BC NLL of the expert action ({args.window}-update mean)")
    ax.set_title("How well each actor fits the demos, and how it acts (50 held-out seeds)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
