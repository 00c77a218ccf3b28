#!/usr/bin/env bash
# Start one RoboHorizon node process:  bash launch_scripts/node.sh NODE [--ros-args ...]
#   NODE: sim_node | playback_node | franka_driver_node | recorder_node | reward_node | keyframe_node | replay_node | actor_node | learner_node
# Example: bash launch_scripts/node.sh sim_node --ros-args -p task:=stack_wine -p resolution:=96
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
if [ $# -lt 1 ] || [ "$1" = "-h" ] || [ "$1" = "--help" ]; then
  sed -n '2,4p' "${BASH_SOURCE[0]}" | sed 's/^# \{0,1\}//'
  exit 0
fi
node="$1"; shift
if [ ! -f "$ROOT/robohorizon_nodes/nodes/$node.py" ]; then
  echo "node.sh: no node named '$node' (see robohorizon_nodes/nodes/)" >&2
  exit 2
fi
# shellcheck disable=SC1091
source "$ROOT/launch_scripts/env.sh"
cd "$ROOT"
exec python -m "robohorizon_nodes.nodes.$node" "$@"
