"""A fake of the ``pylibfranka.Robot`` / ``Gripper`` interface, at exactly the boundary the driver uses.

``FakeFranka`` is the arm (its pose, joints, gripper width survive reconnections); ``fake.robot_factory`` and
``fake.gripper_factory`` are what FrankaArm / the driver node take instead of the real constructors. It records
every commanded motion (``fake.commands``: (kind, pose-or-q, motion_finished)), checks them against Franka's own
Cartesian limits (1.7 m/s, 13 m/s^2: a violation raises ControlException as libfranka's reflex would), and
injects faults: ``inject_reflex(after_ticks)`` raises ``pylibfranka.ControlException`` on that write and keeps the
robot in reflex until ``automatic_error_recovery()``; ``inject_disconnect(after_ticks)`` raises
``NetworkException`` there and on every later call of that connection, and leaves the arm in reflex (as a
controller that stops hearing from libfranka does). The exceptions are pylibfranka's own.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pylibfranka

from robohorizon_nodes.hardware.frames import pose_from_column_major, rot_z

HOME_POSE = np.eye(4)
HOME_POSE[:3, :3] = np.diag([1.0, -1.0, -1.0])   # gripper pointing down, Franka's usual ready orientation
HOME_POSE[:3, 3] = (0.45, 0.0, 0.30)
HOME_Q = (0.0, -0.785, 0.0, -2.356, 0.0, 1.571, 0.785)
PANDA_MAX_SPEED_M_S, PANDA_MAX_ACCELERATION_M_S2 = 1.7, 13.0


@dataclasses.dataclass
class FakeState:
    q: list
    dq: list
    q_d: list
    O_T_EE: list
    O_T_EE_c: list


class FakeDuration:
    def to_sec(self) -> float:
        return 0.001


class FakeControl:
    def __init__(self, fake: "FakeFranka", kind: str, connection: int):
        self.fake, self.kind, self.connection = fake, kind, connection

    def readOnce(self):  # noqa: N802 - pylibfranka's name
        self.fake.check_alive(self.connection)
        return self.fake.state(), FakeDuration()

    def writeOnce(self, command):  # noqa: N802
        self.fake.write(self, command)


class FakeFranka:
    def __init__(self):
        self.pose = HOME_POSE.copy()
        self.pose[:3, :3] = rot_z(0.3) @ self.pose[:3, :3]   # start somewhere else than home
        self.pose[:3, 3] += (0.05, 0.05, 0.05)
        self.q = np.array(HOME_Q) + 0.2
        self.width = 0.03
        self.commands: list[tuple[str, object, bool]] = []
        self.calls: list[str] = []
        self.ticks = 0
        self.reflex_at: int | None = None
        self.disconnect_at: int | None = None
        self.in_reflex = False
        self.connection = 0           # bumps on every Robot(); a dead connection's calls all fail
        self.dead_connection: int | None = None
        self.refuse_connections = False
        self._last_positions: list[np.ndarray] = []

    # ---- fault injection --------------------------------------------------------------------------------------
    def inject_reflex(self, after_ticks: int = 10) -> None:
        self.reflex_at = self.ticks + after_ticks

    def inject_disconnect(self, after_ticks: int = 10) -> None:
        self.disconnect_at = self.ticks + after_ticks

    # ---- what the driver calls --------------------------------------------------------------------------------
    def robot_factory(self, ip: str) -> "FakeRobot":
        self.calls.append(f"Robot({ip})")
        if self.refuse_connections:
            raise pylibfranka.NetworkException(f"libfranka: Connection to {ip} timed out (fake)")
        self.connection += 1
        return FakeRobot(self, self.connection)

    def gripper_factory(self, ip: str) -> "FakeGripper":
        self.calls.append(f"Gripper({ip})")
        if self.refuse_connections:
            raise pylibfranka.NetworkException(f"libfranka gripper: Connection to {ip} timed out (fake)")
        return FakeGripper(self, self.connection)

    def check_alive(self, connection: int) -> None:
        if self.dead_connection is not None and connection <= self.dead_connection:
            raise pylibfranka.NetworkException("libfranka: UDP receive: Timeout (fake)")

    def state(self) -> FakeState:
        flat = list(self.pose.reshape(-1, order="F"))
        q = list(self.q)
        return FakeState(q=q, dq=[0.0] * 7, q_d=q, O_T_EE=flat, O_T_EE_c=flat)

    def write(self, control: FakeControl, command) -> None:
        self.check_alive(control.connection)
        if self.in_reflex:
            raise pylibfranka.ControlException("libfranka: Move command aborted: motion aborted by reflex! (fake)")
        self.ticks += 1
        if self.disconnect_at is not None and self.ticks >= self.disconnect_at:
            # the arm stops with a communication reflex when its controller stops hearing from us
            self.disconnect_at, self.dead_connection, self.in_reflex = None, control.connection, True
            raise pylibfranka.NetworkException("libfranka: UDP receive: Timeout (fake)")
        if self.reflex_at is not None and self.ticks >= self.reflex_at:
            self.reflex_at, self.in_reflex = None, True
            raise pylibfranka.ControlException("libfranka: Move command aborted: motion aborted by reflex! "
                                               "[\"cartesian_reflex\"] (fake)")
        if control.kind == "cartesian":
            pose = pose_from_column_major(command.O_T_EE)
            self._check_limits(pose[:3, 3])
            self.pose = pose
            self.commands.append(("cartesian", pose, bool(command.motion_finished)))
        else:
            self.q = np.asarray(command.q, dtype=np.float64)
            self.commands.append(("joint", self.q.copy(), bool(command.motion_finished)))
            if command.motion_finished and np.allclose(self.q, HOME_Q, atol=1e-6):
                self.pose = HOME_POSE.copy()       # the fake's forward kinematics knows one configuration
        if command.motion_finished:
            self._last_positions = []

    def _check_limits(self, position: np.ndarray) -> None:
        """libfranka's cartesian_motion_generator_velocity/acceleration_limits_violation, as a reflex."""
        self._last_positions = (self._last_positions + [position])[-3:]
        if len(self._last_positions) >= 2:
            v = np.linalg.norm(self._last_positions[-1] - self._last_positions[-2]) / 0.001
            if v > PANDA_MAX_SPEED_M_S:
                self.in_reflex = True
                raise pylibfranka.ControlException(f"cartesian_motion_generator_velocity_limits_violation: "
                                                   f"{v:.2f} m/s (fake)")
        if len(self._last_positions) == 3:
            p0, p1, p2 = self._last_positions
            a = np.linalg.norm(p2 - 2 * p1 + p0) / 1e-6
            if a > PANDA_MAX_ACCELERATION_M_S2:
                self.in_reflex = True
                raise pylibfranka.ControlException(f"cartesian_motion_generator_acceleration_limits_violation: "
                                                   f"{a:.2f} m/s^2 (fake)")

    def cartesian_positions(self) -> np.ndarray:
        return np.array([pose[:3, 3] for kind, pose, _ in self.commands if kind == "cartesian"])


class FakeRobot:
    def __init__(self, fake: FakeFranka, connection: int):
        self.fake, self.connection = fake, connection

    def read_once(self):
        self.fake.check_alive(self.connection)
        return self.fake.state()

    def _start(self, kind: str) -> FakeControl:
        self.fake.check_alive(self.connection)
        if self.fake.in_reflex:
            raise pylibfranka.ControlException("libfranka: cannot start motion: robot is in Reflex mode (fake)")
        self.fake.calls.append(f"start_{kind}")
        return FakeControl(self.fake, kind, self.connection)

    def start_cartesian_pose_control(self, mode):
        assert mode == pylibfranka.ControllerMode.JointImpedance
        return self._start("cartesian")

    def start_joint_position_control(self, mode):
        return self._start("joint")

    def automatic_error_recovery(self) -> None:
        self.fake.check_alive(self.connection)
        self.fake.calls.append("automatic_error_recovery")
        self.fake.in_reflex = False

    def stop(self) -> None:
        self.fake.calls.append("stop")
        self.fake.check_alive(self.connection)


@dataclasses.dataclass
class FakeGripperState:
    width: float
    is_grasped: bool = False


class FakeGripper:
    def __init__(self, fake: FakeFranka, connection: int):
        self.fake, self.connection = fake, connection

    def read_once(self):
        self.fake.check_alive(self.connection)
        return FakeGripperState(self.fake.width)

    def move(self, width: float, speed: float) -> bool:
        self.fake.check_alive(self.connection)
        self.fake.commands.append(("gripper_move", width, True))
        self.fake.width = width
        return True

    def grasp(self, width, speed, force, epsilon_inner=0.005, epsilon_outer=0.005) -> bool:
        self.fake.check_alive(self.connection)
        self.fake.commands.append(("gripper_grasp", width, True))
        self.fake.width = max(width, 0.0)
        return True


class FakeCameras:
    """Publishes the four camera topics (``topics`` in VIEW_NAMES order) from a thread at ``rate_hz``, stamped
    now, 48x64 ``bgr8`` (not square, not rgb: the driver must convert and crop); ``pause()`` stops them so frames
    go stale."""

    def __init__(self, node, topics, rate_hz: float = 50.0):
        import threading

        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import Image

        self._image_class = Image
        self.pubs = [node.create_publisher(Image, t, qos_profile_sensor_data) for t in topics]
        self.period_s = 1.0 / rate_hz
        self.running = threading.Event()
        self.running.set()
        self._stop = threading.Event()
        self.frame = np.zeros((48, 64, 3), np.uint8)
        self.frame[:, 8:56, 0] = 200                     # the centre square, blue channel in bgr8
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self) -> None:
        import time

        while not self._stop.is_set():
            if self.running.is_set():
                now = time.time_ns()
                for pub in self.pubs:
                    msg = self._image_class(height=48, width=64, encoding="bgr8", step=64 * 3,
                                            data=self.frame.tobytes())
                    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
                    pub.publish(msg)
            time.sleep(self.period_s)

    def pause(self) -> None:
        self.running.clear()

    def resume(self) -> None:
        self.running.set()

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(timeout=2.0)
