"""The ROS-free core of the Franka hardware driver: frames, workspace bounds, motion limits, rate keeping,
camera composition, and the session around a ``pylibfranka.Robot`` / ``Gripper`` (nodes/franka_driver_node.py is
the thin ROS adapter). Nothing here imports rclpy; only franka_arm imports pylibfranka, lazily, when an arm is driven."""
