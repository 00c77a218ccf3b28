#!/usr/bin/env bash
<<<<<<< HEAD
# Start learner_node (any --ros-args pass through), e.g.:
#   bash launch_scripts/learner_node.sh --ros-args -p run_dir:=runs/pob/learner -p preset:=cpu -p train.preset:=cpu
=======
# Start learner_node (any --ros-args pass through), e.g.: bash launch_scripts/learner_node.sh --ros-args -p ...
>>>>>>> glaunch
exec bash "$(dirname "${BASH_SOURCE[0]}")/node.sh" learner_node "$@"
