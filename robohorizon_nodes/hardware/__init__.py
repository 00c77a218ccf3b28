"""The ROS-free core of the Franka hardware driver: frames, workspace bounds, motion limits, rate keeping,
camera composition, and the session around a ``pylibfranka.Robot`` / ``Gripper`` (nodes/franka_driver_node.py is
the thin ROS adapter). Nothing here imports rclpy; only franka_arm imports pylibfranka, lazily, when an arm is driven.

Map of the package:
    config.py      the ``franka`` config section: how the driver reaches and moves a Panda / FR3 arm
    frames.py      the actions' world frame <-> the Franka base frame, and libfranka's pose layout
    motion.py      workspace bounds, rest-to-rest trajectories at libfranka's 1 kHz, the driver's step rate
    cameras.py     the contract's four square views composed from any four camera streams
    franka_arm.py  the session around one ``pylibfranka.Robot`` and ``Gripper``: the only code that calls them

Imports run one way: config, frames <- motion <- franka_arm; cameras stands alone.
"""
