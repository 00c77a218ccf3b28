"""The ``franka`` config section: how the hardware driver reaches and moves a Franka (Panda / FR3) arm.

The per-step action limits (``max_delta_m``, ``max_yaw_delta_rad``) and the image resolution are NOT here: the
driver reads them from the ``sim`` section, so the hardware accepts exactly what the simulator accepts.
``nodes/franka_driver_node.py`` declares every field below as a ROS parameter prefixed ``franka.``
(``-p franka.robot_ip:=172.16.0.2``). Nothing is measured on a physical arm yet: the defaults are conservative
choices, each with its reason, to be checked before a first run (README "Running on a real Franka").
"""

from __future__ import annotations

import dataclasses
import math

from robohorizon_nodes.config import register_section

# Panda joint position limits (rad), from Franka's datasheet (libfranka docs "Robot and interface specifications").
PANDA_JOINT_LOW_RAD = (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973)
PANDA_JOINT_HIGH_RAD = (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973)
# Franka's Cartesian limits: translational jerk 6500 m/s^3. A trapezoid's acceleration jumps within one 1 ms tick,
# so max_acceleration_m_s2 / 1 ms must stay under it.
CARTESIAN_JERK_LIMIT_M_S3 = 6500.0
MOTION_TICK_S = 0.001     # libfranka's control loop runs at 1 kHz; every readOnce/writeOnce is one tick


@register_section("franka")
@dataclasses.dataclass
class FrankaConfig:
    robot_ip: str = ""                    # the arm's FCI address; empty = refuse to start (no robot is guessed)
    realtime_enforce: bool = True         # libfranka RealtimeConfig.kEnforce (needs a PREEMPT_RT kernel); false = kIgnore
    connect_timeout_s: float = 2.0        # the TCP probe of robot_ip:1000 (FCI's command port) before connecting
    control_rate_hz: float = 10.0         # one Action per 0.1 s at most (a step never takes less than 1/rate)
    # Each step is a rest-to-rest straight-line Cartesian motion within these limits (conservative: Franka allows
    # 1.7 m/s and 13 m/s^2; 0.25 m/s keeps a 0.02 m step at 10 Hz within reach of a person's stop button).
    max_speed_m_s: float = 0.25
    max_acceleration_m_s2: float = 2.0
    max_yaw_rate_rad_s: float = 1.0
    max_yaw_acceleration_rad_s2: float = 8.0
    # Robot base pose in the world frame of the actions (the sim's robot_base_m, so a policy's world-frame deltas
    # mean the same on both); only a yaw of the base about world z is supported.
    base_in_world_m: tuple[float, float, float] = (-0.55, 0.0, 0.625)
    base_yaw_in_world_rad: float = 0.0
    # Workspace box of the end-effector target, in the robot BASE frame (metres from the base): a step whose target
    # leaves it is rejected (not clipped). x 0.25-0.80 m in front of the base, |y| <= 0.35 m, z 3-50 cm above it.
    workspace_low_m: tuple[float, float, float] = (0.25, -0.35, 0.03)
    workspace_high_m: tuple[float, float, float] = (0.80, 0.35, 0.50)
    # Reset: a joint-space move to this configuration (Franka's "ready" pose), then the gripper opens.
    home_joint_pos_rad: tuple[float, ...] = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
    home_joint_speed_rad_s: float = 0.5
    home_joint_acceleration_rad_s2: float = 1.0
    gripper_open_width_m: float = 0.08    # Franka Hand maximum opening
    gripper_speed_m_s: float = 0.1
    grasp_force_n: float = 20.0
    automatic_error_recovery: bool = False  # after a reflex: Reset calls Robot.automatic_error_recovery() only if true
    max_steps: int = 200                  # episode step limit (done after it)
    tasks: str = ""                       # comma-separated task names Reset accepts; empty = every sim task name
    # Cameras: any four sensor_msgs/Image topics, in VIEW_NAMES order (front, left_shoulder, right_shoulder, wrist).
    camera_topics: tuple[str, ...] = ("cameras/front/image_raw", "cameras/left_shoulder/image_raw",
                                      "cameras/right_shoulder/image_raw", "cameras/wrist/image_raw")
    camera_tolerance_s: float = 0.1       # a view's latest frame must be stamped within this of the step time
    capture_timeout_s: float = 0.5        # after a motion, how long to wait for frames that meet the tolerance
    action_timeout_s: float = 1.0         # an action arriving later than this after its observation missed its step
    # Vertical field of view of each view after the centre crop (degrees): the published intrinsics K.
    camera_fov_deg: tuple[float, float, float, float] = (55.0, 55.0, 55.0, 75.0)

    def validate(self) -> None:
        positive = ("connect_timeout_s", "control_rate_hz", "max_speed_m_s", "max_acceleration_m_s2",
                    "max_yaw_rate_rad_s", "max_yaw_acceleration_rad_s2", "home_joint_speed_rad_s",
                    "home_joint_acceleration_rad_s2", "gripper_speed_m_s", "grasp_force_n", "camera_tolerance_s",
                    "capture_timeout_s", "action_timeout_s")
        for name in positive:
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")
        if self.control_rate_hz > 1.0 / MOTION_TICK_S:
            raise ValueError(f"control_rate_hz must be at most {1.0 / MOTION_TICK_S:.0f} (libfranka's 1 kHz loop)")
        if self.max_acceleration_m_s2 / MOTION_TICK_S > CARTESIAN_JERK_LIMIT_M_S3:
            raise ValueError(f"max_acceleration_m_s2 {self.max_acceleration_m_s2} reached within one 1 ms tick "
                             f"exceeds Franka's jerk limit {CARTESIAN_JERK_LIMIT_M_S3} m/s^3")
        if not all(lo < hi for lo, hi in zip(self.workspace_low_m, self.workspace_high_m)):
            raise ValueError(f"workspace_low_m {self.workspace_low_m} must be below workspace_high_m "
                             f"{self.workspace_high_m} on every axis")
        if len(self.home_joint_pos_rad) != 7:
            raise ValueError(f"home_joint_pos_rad needs 7 values, got {len(self.home_joint_pos_rad)}")
        for i, (q, lo, hi) in enumerate(zip(self.home_joint_pos_rad, PANDA_JOINT_LOW_RAD, PANDA_JOINT_HIGH_RAD)):
            if not lo <= q <= hi:
                raise ValueError(f"home_joint_pos_rad[{i}] = {q} outside the joint's range [{lo}, {hi}] rad")
        if not 0 < self.gripper_open_width_m <= 0.08:
            raise ValueError(f"gripper_open_width_m must be within (0, 0.08] m, got {self.gripper_open_width_m}")
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be positive, got {self.max_steps}")
        if len(self.camera_topics) != 4 or not all(self.camera_topics):
            raise ValueError(f"camera_topics needs four topic names (front, left_shoulder, right_shoulder, wrist), "
                             f"got {list(self.camera_topics)}")
        if not all(0 < f < 180 for f in self.camera_fov_deg):
            raise ValueError(f"camera_fov_deg must be within (0, 180) degrees, got {self.camera_fov_deg}")

    @property
    def control_period_s(self) -> float:
        return 1.0 / self.control_rate_hz
