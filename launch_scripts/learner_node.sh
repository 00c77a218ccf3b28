#!/usr/bin/env bash
# Start learner_node (any --ros-args pass through), e.g.:
#   bash launch_scripts/learner_node.sh --ros-args -p run_dir:=runs/pob/learner -p preset:=cpu -p train.preset:=cpu
exec bash "$(dirname "${BASH_SOURCE[0]}")/node.sh" learner_node "$@"
