"""The ROS edge: message <-> NumPy conversion, QoS profiles, the discovery guard and node start-up.

Only this package and ``robohorizon_nodes.nodes`` import ``rclpy``.

Map of the package:
    discovery_guard.py       refuse to start a graph whose discovery is not pinned to this host
    node_main.py             start-up and shutdown shared by every node process
    params.py                config sections as ROS parameters: every field of a section is a node parameter
    qos.py                   the QoS profile of every topic, each with its reason
    convert.py               NumPy <-> ROS messages at the edge of every node (the layout: data/codec.py)
    sample_batch.py          replay batches <-> ``SampleBatch`` responses (features as float16 bytes)
    service_call.py          a service client with a deadline and backoff on every call
    chunk_sender.py          an actor's finished episodes into replay_node through its spool, none lost
    weights_follower.py      an actor's side of the learner's weights: the topic, with a service poll as fallback
    lockstep_driver_node.py  the ROS side every lock-step driver shares; a driver fills its hooks

Imports run one way: discovery_guard <- node_main; service_call <- chunk_sender, weights_follower;
params <- lockstep_driver_node.
"""
