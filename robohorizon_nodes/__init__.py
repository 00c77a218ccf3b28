"""RoboHorizon: the Recognize-Sense-Plan-Act pipeline as a ROS 2 graph around a ROS-free core.

Stage folders follow the paper: ``recognize`` (§3.2), ``sense`` (§3.3), ``plan`` (§3.4), ``act`` (§3.5);
``sim`` and ``data`` are infrastructure; ``nodes`` and ``ros`` are the only places that import ``rclpy``.

Map of the package:
    config.py       the config registry: every section's dataclass, presets from ``config/<section>.yaml``
    graph_names.py  the graph's topic, service and message-type names
    device_spec.py  the ``device`` setting's spelling (auto, cpu, cuda, cuda:<i>), checked without torch
    torch_device.py that setting as a torch.device, and batches moved there (pinned memory on CUDA)
    sim/            PyBullet scene, Franka Panda, four cameras, the task suite and scripted experts
    data/           episodes, the episode store, the replay, MCAP recording
    recognize/      §3.2: prompts, backends, the plan compiler, the reward-program gate
    sense/          §3.3: keyframes, key-horizons, the KMV-MAE
    plan/           §3.4: the RSSM world model
    act/            §3.5: actor-critic, learner, policy, the BC baseline
    train/          the one-process trainer
    graph/          the ROS-free pieces of the actor/learner graph and its launcher
    results/        what reads a run back: its evaluation, the results table, plots, videos, sweeps
    driver/, hardware/  what every robot driver shares; the Franka driver's core
    ros/, nodes/    the ROS edge and the rclpy nodes
    cli/            the ``robohorizon`` command, one module per verb

Each package's ``__init__`` holds the map of its own modules.
"""

__version__ = "0.1.0"
