#!/usr/bin/env bash
# Start replay_node (any --ros-args pass through), e.g.:
#   bash launch_scripts/replay_node.sh --ros-args -p root:=runs/replay -p mae_run:=runs/mae -p preset:=cpu
exec bash "$(dirname "${BASH_SOURCE[0]}")/node.sh" replay_node "$@"
