#!/usr/bin/env bash
# The prepared GPU check, for a machine the device tool lends (check its status first); under 5 minutes:
#   bash benchmarks/gpu_check.sh
# 1. what torch sees (version, CUDA build, devices); exits 3 with that line where it sees no CUDA device
# 2. the device tests on every device there is: learners, the online MAE, KMV-MAE pretraining
# 3. learner updates/s on CUDA and on the CPU side by side, cpu-preset agent at deter 256 and 1024 (the paper's
#    RSSM size), fp32 and bf16, with peak GPU memory; a table, then one JSON line (benchmarks/learner_speed.py).
# 4. KMV-MAE training samples/s at the cpu and paper presets, on CUDA, then on the CPU (peak GPU memory in the
#    first JSON line; benchmarks/kmv_mae_speed.py).
# Not in it: paper-preset smoke runs of the loop and the graph (they need a paper-preset KMV-MAE pretrained first,
# hours on a CPU; on a GPU: `robohorizon pretrain --preset paper --device cuda`, then `robohorizon train
# --in-process --preset paper --mae RUN`).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$ROOT/launch_scripts/env.sh"
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ($$ % 100) + 1 ))}" ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST MPLBACKEND=Agg
cd "$ROOT"
python - <<'PY'
import sys, torch
n = torch.cuda.device_count()
names = [torch.cuda.get_device_name(i) for i in range(n)]
print(f"gpu_check: torch {torch.__version__}, CUDA build {torch.version.cuda}, {n} CUDA device(s) {names}")
sys.exit(0 if n else 3)
PY
python -m pytest -q tests/test_device.py tests/test_sense_real_demos.py -k "device or cpu or cuda"
threads="$(nproc)"
python benchmarks/learner_speed.py --device cuda cpu --deter 256 1024 --threads "$threads" --precision fp32 bf16 \
    --updates 5
python benchmarks/kmv_mae_speed.py --device cuda --threads "$threads" --steps 20 --paper-steps 10
python benchmarks/kmv_mae_speed.py --device cpu --threads "$threads" --steps 5 --paper-steps 2
