"""Paired comparison of evaluations on the same held-out seeds: which seeds one arm loses and gains against the
other, and the exact two-sided sign test on those flips (McNemar's exact test).

Two evaluations of one seed list differ on single seeds far more than their success rates do (two training seeds of
one arm at 50% / 48% disagree on 15 of 50 seeds), so the rates' Wilson intervals are wide; the flips between
paired evaluations say more: a change that loses 13 seeds and gains 4 is unlikely (p = 0.05) to be a random move.
Several pairs (e.g. one per training seed) are pooled by adding their flips.

Run:  python benchmarks/paired_evals.py BEFORE AFTER [BEFORE2 AFTER2 ...] [--label NAME]
      each an evaluation file (a run's eval.json or `robohorizon eval`'s result file) or a run directory, which
      stands for its eval.json (eval_sensitivity's per-draw output is not read)
Last line: JSON {label, pairs: [{before, after, n, before_successes, after_successes, lost, gained, p}], pooled}.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path


def outcomes(path: str) -> dict[int, bool]:
    """seed -> success of an evaluation file (a run's eval.json or `robohorizon eval`'s result), or of a run
    directory's eval.json."""
    file = Path(path) / "eval.json" if Path(path).is_dir() else Path(path)
    if not file.is_file():
        raise SystemExit(f"{file}: no such evaluation file" + (" (the run has not been evaluated yet?)"
                                                                if Path(path).is_dir() else ""))
    try:
        d = json.loads(file.read_text())
    except json.JSONDecodeError as e:
        raise SystemExit(f"{file}: not JSON ({e})") from None
    per = (d.get("per_episode") or (d.get("eval") or {}).get("per_episode")) if isinstance(d, dict) else None
    if not per:
        raise SystemExit(f"{file}: no per_episode list (is it an evaluation file?)")
    return {int(e["seed"]): bool(e["success"]) for e in per}


def sign_test(lost: int, gained: int) -> float:
    """Exact two-sided binomial test of lost vs gained flips under p = 1/2 (1.0 without flips)."""
    n = lost + gained
    if n == 0:
        return 1.0
    k = min(lost, gained)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2 ** n
    return min(1.0, 2 * tail)


def flips(before: list[bool], after: list[bool]) -> tuple[int, int]:
    """(seeds lost, seeds gained) from ``before`` to ``after``, two outcome lists over the same seeds in one order."""
    return (sum(1 for x, y in zip(before, after) if x and not y),
            sum(1 for x, y in zip(before, after) if y and not x))


def compare(before: str, after: str) -> dict:
    a, b = outcomes(before), outcomes(after)
    if set(a) != set(b):
        raise SystemExit(f"{before} and {after} were not run on the same seeds ({len(set(a) ^ set(b))} differ)")
    lost, gained = flips([a[s] for s in a], [b[s] for s in a])
    return {"before": before, "after": after, "n": len(a), "before_successes": sum(a.values()),
            "after_successes": sum(b.values()), "lost": lost, "gained": gained, "p": sign_test(lost, gained)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("files", nargs="+", help="BEFORE AFTER pairs of evaluation JSON files or run directories")
    ap.add_argument("--label", default="")
    a = ap.parse_args(argv)
    if len(a.files) % 2:
        ap.error("give evaluation files in BEFORE AFTER pairs")
    pairs = [compare(a.files[i], a.files[i + 1]) for i in range(0, len(a.files), 2)]
    lost, gained = sum(p["lost"] for p in pairs), sum(p["gained"] for p in pairs)
    pooled = {"n": sum(p["n"] for p in pairs), "before_successes": sum(p["before_successes"] for p in pairs),
              "after_successes": sum(p["after_successes"] for p in pairs), "lost": lost, "gained": gained,
              "p": sign_test(lost, gained)}
    print(f"{'before':>44} {'after':>44} {'n':>4} {'succ':>9} {'lost':>5} {'gained':>6} {'p':>7}")
    for p in pairs + [dict(pooled, before="pooled", after="")]:
        print(f"{p['before'][-44:]:>44} {p['after'][-44:]:>44} {p['n']:>4} "
              f"{p['before_successes']:>4}>{p['after_successes']:<4} {p['lost']:>5} {p['gained']:>6} {p['p']:>7.3f}")
    print(json.dumps({"label": a.label, "pairs": pairs, "pooled": pooled}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
