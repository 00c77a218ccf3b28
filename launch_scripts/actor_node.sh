#!/usr/bin/env bash
# Start actor_node (any --ros-args pass through); it waits for a driver's reset service, e.g.:
#   bash launch_scripts/actor_node.sh --ros-args -r __ns:=/robohorizon/pair0 -p mae_run:=runs/pob/kmv_mae
exec bash "$(dirname "${BASH_SOURCE[0]}")/node.sh" actor_node "$@"
