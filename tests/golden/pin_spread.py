"""How far each behaviour pin moves when the CPU kernels change, on one machine: the evidence behind
``make_behaviour_pins.TOLERANCES``.

    python tests/golden/pin_spread.py                 # every variant below (about 1 min each on 2 cores)
    python tests/golden/pin_spread.py --variants native torch-default

Machines of one kind differ in CPU model (vector width, FMA, native bf16), and with it in the code paths that
glibc's libm, numpy's SIMD loops, OpenBLAS and torch's ATen pick at run time. Each variant below forces another
path on this machine through the libraries' own switches, computes every pin in a child process, and is compared
with the ``native`` run leaf by leaf with zero tolerance: the largest float deviation (absolute, and relative to
the value) and the largest step shift of each section, and every exact leaf that differs. It then checks each
variant against the stored pins with the real tolerances, as the test does. The last line is one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(ROOT))

from tests.golden import make_behaviour_pins as pins  # noqa: E402

VARIANTS = {
    "native": {},
    "torch-default": {"ATEN_CPU_CAPABILITY": "default"},     # ATen's scalar kernels instead of AVX2
    "libm-no-fma": {"GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA"},   # libm's SSE2 exp/log/pow/sin paths
    "numpy-no-avx2": {"NPY_DISABLE_CPU_FEATURES": "AVX2 FMA3 AVX512F AVX512CD AVX512_SKX AVX512_CLX "
                                                  "AVX512_CNL AVX512_ICL AVX512_SPR"},
    "openblas-sandybridge": {"OPENBLAS_CORETYPE": "SandyBridge"},
}


def compute(variant: str, out: Path) -> dict:
    env = dict(os.environ, **VARIANTS[variant])
    subprocess.run([sys.executable, str(HERE / "make_behaviour_pins.py"), "--dump", str(out)], env=env,
                   check=True, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return json.loads(out.read_text())


def spread(expected, actual, stats: dict, key: str = "", margin_keys=()) -> None:
    """Accumulate into ``stats`` the largest float deviations, step shifts and exact mismatches."""
    if isinstance(expected, dict) and isinstance(actual, dict):
        for k in set(expected) | set(actual):
            if k in expected and k in actual:
                spread(expected[k], actual[k], stats, str(k), margin_keys)
            else:
                stats["exact_mismatches"] += 1
        return
    if isinstance(expected, list) and isinstance(actual, list):
        if len(expected) != len(actual):
            stats["exact_mismatches"] += 1
            return
        for e, a in zip(expected, actual):
            spread(e, a, stats, key, margin_keys)
        return
    if isinstance(expected, float) and isinstance(actual, float) and math.isfinite(expected):
        d = abs(actual - expected)
        stats["max_abs"] = max(stats["max_abs"], d)
        if abs(expected) > 1e-3:
            stats["max_rel"] = max(stats["max_rel"], d / abs(expected))
        stats["floats_changed"] += int(d > 0)
    elif pins._is_int(expected) and pins._is_int(actual) and key in margin_keys:
        stats["max_step_shift"] = max(stats["max_step_shift"], abs(expected - actual))
    elif expected != actual:
        stats["exact_mismatches"] += 1


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    args = parser.parse_args(argv)
    variants = ["native"] + [v for v in args.variants if v != "native"]
    golden = json.loads(pins.GOLDEN_PATH.read_text())
    results, figures = {}, {}
    with tempfile.TemporaryDirectory() as tmp:
        for v in variants:
            t0 = time.monotonic()
            results[v] = compute(v, Path(tmp) / f"{v}.json")
            print(f"{v}: computed in {time.monotonic() - t0:.0f} s", file=sys.stderr)
    print(f"{'variant':<22}{'section':<16}{'floats moved':>13}{'max |d|':>11}{'max rel':>10}{'step shift':>11}"
          f"{'exact diffs':>12}{'vs golden':>10}")
    for v in variants:
        figures[v] = {}
        for section in results["native"]:
            tol = pins.TOLERANCES.get(section, pins.Tolerance())
            stats = {"max_abs": 0.0, "max_rel": 0.0, "max_step_shift": 0, "exact_mismatches": 0, "floats_changed": 0}
            spread(results["native"][section], results[v][section], stats, margin_keys=tol.margin_keys)
            failures = len(pins.differences(golden.get(section), results[v][section], section, tol))
            stats["golden_failures"] = failures
            figures[v][section] = stats
            print(f"{v:<22}{section:<16}{stats['floats_changed']:>13}{stats['max_abs']:>11.2e}"
                  f"{stats['max_rel']:>10.1e}{stats['max_step_shift']:>11}{stats['exact_mismatches']:>12}"
                  f"{'ok' if not failures else f'{failures} off':>10}")
    print(json.dumps({"pin_spread": figures, "variants": {v: VARIANTS[v] for v in variants}}))
    return 0 if all(s["golden_failures"] == 0 for f in figures.values() for s in f.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
