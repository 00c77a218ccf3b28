"""The session around one ``pylibfranka.Robot`` and ``Gripper``: the only code that calls them (ROS-free).

    arm = FrankaArm(cfg, robot_factory, gripper_factory)      # factories: ip -> Robot / Gripper (tests: fakes)
    arm.connect(); arm.go_home(); arm.step(delta_world_m, yaw_rad, gripper_open)   # each raises ArmFault

Every call into libfranka is wrapped: a ``ControlException`` (reflex, limit violation), ``NetworkException``
(lost connection) or any other ``FrankaException``/``RuntimeError`` from the bindings stops the motion and becomes
:class:`ArmFault` (``kind`` + message); the arm is then ``faulted`` until :meth:`go_home` clears it —
by ``Robot.automatic_error_recovery()`` only when ``automatic_error_recovery`` is configured, by reconnecting
after a lost connection. A step's Cartesian motion is planned by hardware/motion.py and streamed tick by tick
through ``start_cartesian_pose_control(ControllerMode.JointImpedance)`` / ``readOnce`` / ``writeOnce``.
"""

from __future__ import annotations

import dataclasses
import socket
from typing import Any, Callable

import numpy as np

from robohorizon_nodes.hardware.config import FrankaConfig
from robohorizon_nodes.hardware.frames import BaseFrame, displaced_pose, pose_from_column_major, pose_to_column_major
from robohorizon_nodes.hardware.motion import CartesianLimits, Workspace, cartesian_step, joint_move

ARM_JOINT_NAMES = tuple(f"panda_joint{i}" for i in range(1, 8))
JOINT_NAMES = ARM_JOINT_NAMES + ("panda_finger_joint1", "panda_finger_joint2")   # the sim's order (sim/robot.py)
FCI_PORT = 1000     # libfranka's command port on the robot (TCP); answers when FCI is enabled in Desk


class ArmFault(RuntimeError):
    """libfranka stopped a motion or lost the robot. ``kind``: reflex | network | command | not_connected."""

    def __init__(self, kind: str, message: str):
        super().__init__(f"{kind}: {message}")
        self.kind = kind


@dataclasses.dataclass
class ArmReading:
    """What the arm reports after a step or reset (base frame)."""

    joint_pos: np.ndarray        # (9,) 7 arm joints (rad) then the two fingers (m, half the width each)
    joint_vel: np.ndarray        # (9,) rad/s; finger velocities 0 (the gripper does not report them)
    ee_pose: np.ndarray          # (4, 4) O_T_EE, base frame
    gripper_width_m: float
    gripper_open: bool           # the commanded state


def probe_fci(ip: str, timeout_s: float) -> str | None:
    """None if ``ip``'s FCI port accepts a TCP connection within ``timeout_s``, else the reason."""
    try:
        with socket.create_connection((ip, FCI_PORT), timeout=timeout_s):
            return None
    except OSError as exc:
        return f"robot {ip} does not answer on the FCI port {FCI_PORT} within {timeout_s} s: {exc}"


def pylibfranka_factories(cfg: FrankaConfig) -> tuple[Callable[[str], Any], Callable[[str], Any]]:
    """The real ``Robot`` / ``Gripper`` constructors (the only place pylibfranka is imported)."""
    import pylibfranka  # noqa: PLC0415

    rt = pylibfranka.RealtimeConfig.kEnforce if cfg.realtime_enforce else pylibfranka.RealtimeConfig.kIgnore
    return (lambda ip: pylibfranka.Robot(ip, rt)), pylibfranka.Gripper


def _commands():
    import pylibfranka  # noqa: PLC0415

    return pylibfranka


class FrankaArm:
    def __init__(self, cfg: FrankaConfig, robot_factory: Callable[[str], Any], gripper_factory: Callable[[str], Any]):
        self.cfg = cfg
        self._make_robot, self._make_gripper = robot_factory, gripper_factory
        self.frame = BaseFrame(cfg.base_in_world_m, cfg.base_yaw_in_world_rad)
        self.workspace = Workspace(cfg.workspace_low_m, cfg.workspace_high_m)
        self.limits = CartesianLimits(cfg.max_speed_m_s, cfg.max_acceleration_m_s2, cfg.max_yaw_rate_rad_s,
                                      cfg.max_yaw_acceleration_rad_s2, cfg.control_period_s)
        self.robot: Any = None
        self.gripper: Any = None
        self.fault: ArmFault | None = None
        self.target: np.ndarray | None = None     # the pose the last step commanded (base frame)
        self.gripper_open = True
        self.motions: int = 0

    # ---- libfranka calls, each wrapped ------------------------------------------------------------------------
    def _guard(self, what: str, call: Callable[[], Any]) -> Any:
        lib = _commands()
        try:
            return call()
        except lib.NetworkException as exc:
            self.robot = self.gripper = None            # the connection is gone: reconnect on the next reset
            raise self._faulted("network", f"{what}: {exc}") from exc
        except lib.ControlException as exc:
            raise self._faulted("reflex", f"{what}: {exc}") from exc
        except (lib.FrankaException, lib.CommandException, lib.InvalidOperationException, RuntimeError) as exc:
            raise self._faulted("command", f"{what}: {type(exc).__name__}: {exc}") from exc

    def _faulted(self, kind: str, message: str) -> ArmFault:
        self.fault = ArmFault(kind, message)
        if self.robot is not None:
            try:
                self.robot.stop()                         # stop whatever motion libfranka still runs
            except Exception:  # noqa: BLE001 - already failing; the original fault is what gets reported
                pass
        return self.fault

    def connect(self) -> None:
        ip = self.cfg.robot_ip
        self.robot = self._guard("connect Robot", lambda: self._make_robot(ip))
        self.gripper = self._guard("connect Gripper", lambda: self._make_gripper(ip))

    # ---- reading ----------------------------------------------------------------------------------------------
    def read(self) -> ArmReading:
        if self.robot is None:
            raise ArmFault("not_connected", "no connection to the robot")
        state = self._guard("Robot.read_once", self.robot.read_once)
        width = float(self._guard("Gripper.read_once", self.gripper.read_once).width)
        q, dq = np.asarray(state.q, np.float64), np.asarray(state.dq, np.float64)
        return ArmReading(joint_pos=np.concatenate([q, [width / 2, width / 2]]),
                          joint_vel=np.concatenate([dq, [0.0, 0.0]]), ee_pose=pose_from_column_major(state.O_T_EE),
                          gripper_width_m=width, gripper_open=self.gripper_open)

    # ---- moving -----------------------------------------------------------------------------------------------
    def plan_target(self, delta_world_m, yaw_delta_rad: float) -> tuple[np.ndarray, str | None]:
        """The next target pose (base frame) and the workspace violation, if any (nothing moves here)."""
        if self.target is None:
            raise ArmFault("not_connected", "no target pose: reset first")
        target = displaced_pose(self.target, delta_world_m, yaw_delta_rad, self.frame)
        return target, self.workspace.violation(target[:3, 3])

    def step(self, delta_world_m, yaw_delta_rad: float, gripper_open: bool) -> None:
        """One accepted action: the rest-to-rest Cartesian motion, then the gripper if its state changed."""
        if self.fault is not None:
            raise self.fault
        target, violation = self.plan_target(delta_world_m, yaw_delta_rad)
        if violation:
            raise ValueError(violation)       # the node checks first; this keeps the arm safe if it did not
        self._run_cartesian(target, yaw_delta_rad)
        self.target = target
        if gripper_open != self.gripper_open:
            self._set_gripper(gripper_open)

    def _run_cartesian(self, target: np.ndarray, yaw_delta_rad: float) -> None:
        lib = _commands()
        control = self._guard("start_cartesian_pose_control",
                              lambda: self.robot.start_cartesian_pose_control(lib.ControllerMode.JointImpedance))
        state, _ = self._guard("readOnce", control.readOnce)
        start = pose_from_column_major(state.O_T_EE_c)      # the last commanded pose: continuous with it
        poses = cartesian_step(start, target, yaw_delta_rad, self.limits)
        for i, pose in enumerate(poses):
            command = lib.CartesianPose(pose_to_column_major(pose))
            command.motion_finished = i == len(poses) - 1
            self._guard("writeOnce", lambda c=command: control.writeOnce(c))
            if not command.motion_finished:
                self._guard("readOnce", control.readOnce)
        self.motions += 1

    def _set_gripper(self, open_: bool) -> None:
        cfg = self.cfg
        if open_:
            self._guard("Gripper.move", lambda: self.gripper.move(cfg.gripper_open_width_m, cfg.gripper_speed_m_s))
        else:   # close on whatever is there: success for any final width in [0, open width]
            self._guard("Gripper.grasp", lambda: self.gripper.grasp(0.0, cfg.gripper_speed_m_s, cfg.grasp_force_n,
                                                                    0.0, cfg.gripper_open_width_m))
        self.gripper_open = open_

    def go_home(self) -> str:
        """Recover if allowed, move to ``home_joint_pos_rad`` in joint space, open the gripper; return a summary.
        ArmFault when the arm is faulted and recovery is not configured (or fails)."""
        lib = _commands()
        summary = []
        if self.fault is not None:
            previous = self.fault
            if self.robot is None:                         # lost network: a fresh connection
                self.connect()
                summary.append("reconnected")
            if previous.kind == "network" and self.cfg.automatic_error_recovery:
                # a lost connection usually leaves the arm in a communication reflex: clear it as configured
                self._guard("automatic_error_recovery", self.robot.automatic_error_recovery)
                summary.append("recovered")
            elif previous.kind != "network":
                if not self.cfg.automatic_error_recovery:
                    raise ArmFault(previous.kind, f"{previous}; the arm stays stopped: recover it (Desk / pilot "
                                   "buttons) or set franka.automatic_error_recovery:=true, then Reset again")
                self._guard("automatic_error_recovery", self.robot.automatic_error_recovery)
                summary.append("recovered from " + previous.kind)
            self.fault = None
        elif self.robot is None:
            self.connect()
        control = self._guard("start_joint_position_control",
                              lambda: self.robot.start_joint_position_control(lib.ControllerMode.JointImpedance))
        state, _ = self._guard("readOnce", control.readOnce)
        path = joint_move(state.q_d, self.cfg.home_joint_pos_rad, self.cfg.home_joint_speed_rad_s,
                          self.cfg.home_joint_acceleration_rad_s2)
        for i, q in enumerate(path):
            command = lib.JointPositions([float(v) for v in q])
            command.motion_finished = i == len(path) - 1
            self._guard("writeOnce", lambda c=command: control.writeOnce(c))
            if not command.motion_finished:
                self._guard("readOnce", control.readOnce)
        self._set_gripper(True)
        self.target = self.read().ee_pose
        summary.append(f"home in {len(path) / 1000:.2f} s")
        return ", ".join(summary)
