"""Draw the learning arms of a results JSON (benchmarks/results/learning/*.json): each arm's success rate per
training seed with its 95% Wilson interval, one row per arm, so the one-knob comparisons read at a glance.

    python benchmarks/learning_arms.py benchmarks/results/learning/phone_on_base_demo_only.json \\
        --match "fresh KMV-MAE" --out docs/images/learning_arms_fresh_encoder.png

``--match`` keeps the arms whose name contains the text (all by default). An arm's ``label`` field, where given, is
its row's name; otherwise the name is shortened. Prints one line per arm and seed, and
ends with one JSON line {arm: {updates: {seed: success_rate}}}.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path


def _shortened(name: str) -> str:
    """An arm's full name without what its rows share (encoder, the joint agent's common settings, wording)."""
    label = re.sub(r", \w+ KMV-MAE \(same settings\)", "", name)
    label = label.replace("+ feat_standardize + actor_obs", "joint").split(" (--agent bc")[0]
    label = re.sub(r"[\d,]+ demo-only updates then [\d,]+ env steps", "then env steps", label)
    label = label.replace(" with actor_lr ", ", actor_lr ").replace(" after the cycle", " after")
    label = re.sub(r"actor_cycle_updates=(\d+) \(actor_cycle_lr ([\de.-]+)\)", r"one-cycle \2 over \1", label)
    label = label.replace("+ bc_scale=1000 + actor_state=false + one-cycle", "+ no state + one-cycle")
    label = re.sub(r", [\d,]+ demo-only updates then ([\d,]+) more demo-only updates", r", then \1 demo-only",
                   label)
    label = re.sub(r" \(the actor held still;[^)]*\)| \(no env steps\)| \(BC alone's direction[^)]*\)", "",
                   label)
    label = label.replace(" and bc_scale 1e6", ", bc_scale 1e6")
    label = label.replace("BC alone at the cpu defaults (2,500 updates, one-cycle AdamW 1e-3)", "BC alone")
    label = re.sub(r" \((the last 12 own|the previous action's gripper|imagination only from)[^)]*\)", "",
                   label)
    label = label.replace(" and imag_starts=demo", ", imag_starts=demo")
    label = re.sub(r"^(BC alone \+ .*), \w+ KMV-MAE$", r"\1", label)
    return label


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", type=Path, help="a learning results JSON with an 'arms' list")
    ap.add_argument("--match", default="", help="keep arms whose name contains this text")
    ap.add_argument("--out", type=Path, required=True, help="the PNG to write")
    args = ap.parse_args()
    try:
        arms = json.loads(args.results.read_text())["arms"]
    except (OSError, ValueError, KeyError) as exc:
        print(f"learning_arms: {args.results}: {exc}", file=sys.stderr)
        return 2
    rows: dict[tuple, list[dict]] = {}     # one row per arm: its full name, updates and env steps
    groups: dict[tuple, str] = {}          # the row's shortened label
    for arm in arms:
        if args.match in arm["arm"] and arm.get("success_ci95"):
            label = arm.get("label") or _shortened(arm["arm"])   # the entry's own short label, where given
            if len(label) > 100:
                label = label[:97] + "..."
            steps = arm.get("env_steps", 0)
            updates = arm.get("updates", arm.get("bc_updates", 0))   # actor refits record only their BC updates
            label += f" | {updates} upd" + (f", {steps} env" if steps else "")
            key = (arm["arm"], updates, steps)
            groups.setdefault(key, label)
            rows.setdefault(key, []).append(arm)
    if not rows:
        print(f"learning_arms: no arm matches {args.match!r}", file=sys.stderr)
        return 2
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig, ax = plt.subplots(figsize=(12, 0.45 * len(rows) + 1.5))
    summary: dict[str, dict] = {}
    labels = [groups[key] for key in rows]
    labels = [f"{text} ({labels[:i].count(text) + 1})" if labels.count(text) > 1 else text   # shortened alike
              for i, text in enumerate(labels)]
    for y, (label, runs) in enumerate(zip(labels, rows.values())):
        for arm in runs:
            seed = arm.get("training_seed")
            low, high = arm["success_ci95"]
            rate = arm["success_rate"]
            offset = -0.12 if seed == 0 else 0.12
            ax.errorbar(100 * rate, y + offset, xerr=[[100 * (rate - low)], [100 * (high - rate)]], fmt="o",
                        color="C0" if seed == 0 else "C1", capsize=3, label=f"training seed {seed}" if y == 0 else None)
            print(f"{label} seed {seed}: {100 * rate:.0f}% ({100 * low:.0f}-{100 * high:.0f})")
            summary.setdefault(label, {})[str(seed)] = rate
    ax.set_yticks(range(len(rows)), labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel("success on 50 held-out seeds, % (95% Wilson interval)")
    ax.set_xlim(0, 100)
    ax.grid(axis="x", alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110, bbox_inches="tight")   # the longest arm names reach past the figure's edge
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
