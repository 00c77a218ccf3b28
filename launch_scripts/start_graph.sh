#!/usr/bin/env bash
# Start the actor/learner graph under supervisord, or show its status:
#   bash launch_scripts/start_graph.sh --task T --preset cpu --actors N [--run DIR] [--mae RUN] [--demos DIR]
#        [--only ROLES] [--pair-offset K] [--image-every-n N] [--param ROLE:NAME:=VALUE]
#        [--driver sim|franka|playback] [--robot-ip ADDR] [--camera-topics T1,T2,T3,T4] [--recording FILE.mcap]
#   bash launch_scripts/start_graph.sh --status [--run DIR]      # supervisorctl status (unix socket in DIR)
# DIR defaults to runs/graph; logs in DIR/logs/<node>.log; stop with launch_scripts/stop_graph.sh [--run DIR].
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$ROOT/launch_scripts/env.sh"
cd "$ROOT"
export PYTHONPATH="$ROOT${PYTHONPATH:+:$PYTHONPATH}"
if [ $# -ge 1 ] && { [ "$1" = "-h" ] || [ "$1" = "--help" ]; }; then
  sed -n '2,8p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'
  exec python -m robohorizon_nodes.graph.launcher start --help
fi
for arg in "$@"; do
  if [ "$arg" = "--status" ]; then
    args=()
    for a in "$@"; do [ "$a" = "--status" ] || args+=("$a"); done
    exec python -m robohorizon_nodes.graph.launcher status "${args[@]}"
  fi
done
exec python -m robohorizon_nodes.graph.launcher start "$@"
