"""PyBullet analogues of the paper's RLBench tasks (Appendix "RLBench Tasks") and its three FurnitureBench
assembly tasks (Appendix "FurnitureBench Tasks"); no ROS imports here.

Map of the package:
    config.py       the ``sim`` config section (resolution, physics rate, action limits, camera poses, cache dir)
    task_spec.py    Stage / TaskSpec: a task's stages, descriptions and privileged task-state interface
    task.py         Task base class + waypoint expert (how to add a task: its module docstring, docs/sim.md)
    waypoints.py    the experts' motion pieces: pick, lift, place, pick_and_place, straight_line
    placement.py    seeded object placement: random_side, sample_apart
    tasks/          one module per task (tasks/shoe_box.py: what the two shoe tasks share) and the registry
                    ``TASKS`` (``make_task(name)``)
    scene.py        Scene: table + Franka Panda + four cameras + one task; ``reset(task, seed)`` / ``step(action)``
    robot.py        the Panda: IK end-effector control, coupled fingers, proprioception
    cameras.py      front / left_shoulder / right_shoulder / wrist views, intrinsics K
    shapes.py       rigid bodies from primitives (open_box_parts: bins, stands);  assets.py: the low-poly Panda URDF
    articulated.py  URDF-text furniture (drawers, cabinets, shoe box) for the long-horizon tasks
    threads.py      push-to-screw sockets for the furniture-assembly tasks (lamp, round_table, cabinet)
    frames.py       frames, joints and contacts of PyBullet bodies (to_world, joint_index, fingers_touch_link)
    env.py          gymnasium env, ``rollout_expert`` (scripted demo -> Episode)

Imports run one way: task_spec <- task <- tasks/ <- scene <- env (a task sees the scene only through the
``TaskScene`` protocol in task.py, so task.py never imports scene.py).
"""
