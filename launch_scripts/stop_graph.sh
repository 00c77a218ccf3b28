#!/usr/bin/env bash
# Stop the graph started by start_graph.sh:  bash launch_scripts/stop_graph.sh [--run DIR]   (default runs/graph)
# SIGTERM to its supervisord (every node gets SIGINT, SIGKILL after stopwaitsecs), then SIGTERM/SIGKILL to any
# process still carrying this run's ROBOHORIZON_GRAPH_RUN marker — exactly the processes the graph started.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$ROOT/launch_scripts/env.sh"
cd "$ROOT"
export PYTHONPATH="$ROOT${PYTHONPATH:+:$PYTHONPATH}"
exec python -m robohorizon_nodes.graph.launcher stop "$@"
