#!/usr/bin/env bash
# Drive a real Franka through the driver contract (README "Running on a real Franka"), e.g.:
#   bash launch_scripts/franka_driver_node.sh --ros-args -p franka.robot_ip:=172.16.0.2 -p franka.camera_topics:=[a,b,c,d]
# Refuses at once (exit 1, the reason on stderr) without franka.robot_ip or when that address does not answer.
exec bash "$(dirname "${BASH_SOURCE[0]}")/node.sh" franka_driver_node "$@"
