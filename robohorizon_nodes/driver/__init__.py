"""What every robot driver shares (sim_node, a hardware driver, MCAP playback): the lock-step action check.

The contract itself is written down in ``msgs/DRIVER_CONTRACT.md``.

Map of the package:
    lockstep.py  which action a driver may accept next, and why it rejects the others
    playback.py  recorded episodes as a driver: the second implementation of the contract

Neither module imports the other; the ROS side they serve is ros/lockstep_driver_node.py.
"""
