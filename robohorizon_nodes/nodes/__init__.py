"""rclpy nodes, one per file; each is a thin adapter around the core (run ``python -m`` on a module).

Map of the package:
    sim_node.py            the PyBullet simulator as a lock-step robot driver (msgs/DRIVER_CONTRACT.md)
    playback_node.py       a recorded MCAP replayed through the same driver contract
    franka_driver_node.py  a Franka arm (pylibfranka, hardware/) behind the driver contract
    reward_node.py         Recognize on the graph (paper §3.2): gated reward programs, rewards by step id
    keyframe_node.py       keyframe discovery and key-horizon segmentation as a service (paper §3.3)
    actor_node.py          the policy at control time (paper §3.5), lock-step with the driver of its namespace
    replay_node.py         the disk-backed replay as services (insert, sample, stats)
    learner_node.py        the world model + actor-critic Learner (paper §3.4-3.5) trained from replay batches
    recorder_node.py       a chosen set of topics recorded to one MCAP file

No node imports another; each imports the core and ros/ (the drivers through ros/lockstep_driver_node.py).
"""
