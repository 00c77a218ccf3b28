"""franka_driver_node: a Franka arm (pylibfranka) behind the driver contract (msgs/DRIVER_CONTRACT.md).

Same topics and service as sim_node (``observation``, ``action``, ``reset``), plus ``driver_status``
(diagnostic_msgs/DiagnosticStatus, latched): ERROR with the libfranka error when a reflex, a lost connection or a
failed command stopped the arm, OK after a Reset brought it back. Parameters: the ``sim`` section (its
``max_delta_m`` / ``max_yaw_delta_rad`` / ``resolution`` are the contract's: the arm accepts what the simulator
accepts) and the ``franka`` section prefixed ``franka.`` (hardware/config.py: ``franka.robot_ip``,
``franka.camera_topics``, limits, home pose, ``franka.automatic_error_recovery``), and ``task``.

Each accepted action is one rest-to-rest Cartesian motion of at least 1 / ``franka.control_rate_hz`` seconds
(hardware/motion.py), then the gripper if its state changed, then one observation: the robot state and the four
camera views (hardware/cameras.py) stamped within ``franka.camera_tolerance_s`` of the step's end. Rejected
(no motion, same step_id, reason in ``status``): the contract's cases, a target outside the workspace, a stale
or missing camera frame, an action later than ``franka.action_timeout_s``. A libfranka error ends the episode
(``done``, status ``fault: ...``); the node keeps serving Reset, which recovers only with
``franka.automatic_error_recovery:=true``. No privileged task state is published (``state_names`` empty).
Reset moves to ``franka.home_joint_pos_rad``; a person or a script resets the scene for the task it names.
The robot is injectable (``robot_factory`` / ``gripper_factory``: tests pass tests/fake_franka.py).
"""

from __future__ import annotations

import sys
import threading
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Image

from robohorizon_msgs.msg import MultiViewObservation
from robohorizon_msgs.srv import Reset
from robohorizon_nodes.data.episode import VIEW_NAMES
from robohorizon_nodes.hardware.cameras import CameraComposer, CameraFrameError, frame_to_rgb
from robohorizon_nodes.hardware.franka_arm import JOINT_NAMES, ArmFault, FrankaArm, probe_fci, pylibfranka_factories
from robohorizon_nodes.hardware.motion import StepDeadline
from robohorizon_nodes.ros import convert, qos
from robohorizon_nodes.ros.lockstep_driver_node import LockstepDriverNode
from robohorizon_nodes.ros.node_main import run_node
from robohorizon_nodes.ros.params import declare_node_parameters, declare_section
from robohorizon_nodes.sim.cameras import intrinsics_from_fov

STATUS_TOPIC = "driver_status"


class FrankaDriverNode(LockstepDriverNode):
    def __init__(self, robot_factory=None, gripper_factory=None, **kwargs):
        super().__init__("franka_driver_node", **kwargs)   # the sim section: action limits, resolution
        self.cfg = cfg = declare_section(self, "franka", default_preset="", prefix="franka.")
        self.task = declare_node_parameters(self, {"task": "phone_on_base"})["task"]
        if not cfg.robot_ip:
            raise ValueError("franka_driver_node needs -p franka.robot_ip:=<the arm's FCI address> "
                             "(README 'Running on a real Franka')")
        if robot_factory is None:       # the real arm: refuse at once, with the reason, if it does not answer
            problem = probe_fci(cfg.robot_ip, cfg.connect_timeout_s)
            if problem:
                raise ConnectionError(f"{problem} (is FCI enabled in Desk, the arm unlocked, the cable in?)")
            robot_factory, gripper_factory = pylibfranka_factories(cfg)
        from robohorizon_nodes.sim.tasks import TASKS  # noqa: PLC0415  (task names only, no pybullet)

        self.known_tasks = [t for t in cfg.tasks.split(",") if t] or list(TASKS)
        self.validate_reset(self.task)
        self.arm = FrankaArm(cfg, robot_factory, gripper_factory)
        self.arm.connect()                # ArmFault: the process ends with libfranka's message
        self.camera_k = {v: intrinsics_from_fov(f, self.sim_cfg.resolution) for v, f in zip(VIEW_NAMES,
                                                                                             cfg.camera_fov_deg)}
        self.composer = CameraComposer(dict(zip(VIEW_NAMES, cfg.camera_topics)), self.sim_cfg.resolution,
                                       cfg.camera_tolerance_s)
        self.deadline = StepDeadline(cfg.action_timeout_s)
        self.status_pub = self.create_publisher(DiagnosticStatus, STATUS_TOPIC, qos.LATCHED)
        self._start_cameras()
        self.start_serving()
        self._status(DiagnosticStatus.OK, "connected", "ok")
        self.get_logger().info(f"franka_driver_node ready: robot {cfg.robot_ip}, cameras {list(cfg.camera_topics)}, "
                               f"{cfg.control_rate_hz} Hz, max_delta_m={self.sim_cfg.max_delta_m}")

    # ---- cameras: their own node and thread, so frames keep arriving while a motion blocks this one -----------
    def _start_cameras(self) -> None:
        self._camera_node = Node("franka_driver_cameras", namespace=self.get_namespace(), context=self.context)
        for view, topic in zip(VIEW_NAMES, self.cfg.camera_topics):
            self._camera_node.create_subscription(Image, topic, lambda m, v=view: self._on_image(v, m),
                                                  qos_profile_sensor_data)
        self._camera_executor = SingleThreadedExecutor(context=self.context)
        self._camera_executor.add_node(self._camera_node)
        self._camera_thread = threading.Thread(target=self._spin_cameras, name="franka-cameras", daemon=True)
        self._stop = threading.Event()
        self._camera_thread.start()

    def _spin_cameras(self) -> None:
        while not self._stop.is_set() and self.context.ok():
            self._camera_executor.spin_once(timeout_sec=0.05)

    def _on_image(self, view: str, msg: Image) -> None:
        try:
            rgb = frame_to_rgb(msg.data, msg.height, msg.width, msg.encoding, msg.step, view=view)
        except CameraFrameError as exc:
            self.get_logger().warning(f"dropped a frame: {exc}", throttle_duration_sec=5.0)
            return
        self.composer.add(view, rgb, msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)

    def _images(self) -> dict[str, np.ndarray]:
        """The four views within the tolerance of now, waiting up to capture_timeout_s for fresh frames."""
        give_up = time.monotonic() + self.cfg.capture_timeout_s
        reference = time.time_ns()
        while self.composer.problem(reference) and time.monotonic() < give_up:
            time.sleep(0.005)
        return self.composer.compose(reference)

    # ---- observations and status ------------------------------------------------------------------------------
    def _status(self, level: bytes, message: str, kind: str) -> None:
        self.status_pub.publish(DiagnosticStatus(level=level, name=self.get_fully_qualified_name(), message=message,
                                                 hardware_id=self.cfg.robot_ip,
                                                 values=[KeyValue(key="kind", value=kind)]))

    def _fault(self, exc: Exception) -> str:
        self.get_logger().error(f"stopped: {exc}")
        self._status(DiagnosticStatus.ERROR, str(exc), getattr(exc, "kind", "camera"))
        return f"fault: {exc}"

    def _observation(self, step_id: int, status: str = "") -> MultiViewObservation:
        """The message for ``step_id`` (done at the step limit or on a fault); raises ArmFault / CameraFrameError."""
        reading = self.arm.read()
        images = self._images()
        msg = convert.observation_to_msg(
            images=images, joint_names=JOINT_NAMES, joint_pos=reading.joint_pos, joint_vel=reading.joint_vel,
            gripper_opening_m=reading.gripper_width_m, gripper_open=reading.gripper_open, state={},
            episode_id=self.gate.episode_id, step_id=step_id, task=self.task,
            done=bool(status) or step_id >= self.cfg.max_steps, success=False, camera_k=self.camera_k,
            stamp_ns=time.time_ns(), status=status)
        self.deadline.start(time.monotonic())
        return msg

    # ---- the contract ------------------------------------------------------------------------------------------
    def validate_reset(self, task: str) -> None:
        if task and task not in self.known_tasks:
            raise ValueError(f"unknown task {task!r}; this driver accepts: {', '.join(self.known_tasks)}")

    def on_reset(self, request: Reset.Request, response: Reset.Response) -> Reset.Response:
        try:
            self.validate_reset(request.task)
            summary = self.arm.go_home()
            self.task = request.task or self.task
            self.gate.start_episode()
            msg = self._observation(0)
        except ValueError as exc:                      # unknown task; CameraFrameError is a ValueError too
            response.ok, response.message = False, str(exc)
            return response
        except ArmFault as exc:
            response.ok, response.message = False, self._fault(exc)
            return response
        self._status(DiagnosticStatus.OK, f"episode {self.gate.episode_id}: {summary}", "ok")
        response.observation = self.publish_observation(msg)
        response.ok = True
        response.message = (f"episode {self.gate.episode_id}: task {self.task} (reset the scene for it by hand or "
                            f"script; seed {request.seed} unused on hardware); arm {summary}")
        return response

    def extra_rejection(self, delta_m, yaw_delta_rad: float) -> str | None:
        late = self.deadline.missed(time.monotonic())
        if late:        # answer with a fresh observation of the same step, so a resend is judged on new data
            try:
                self.last_msg = self._observation(self.gate.step_id)
            except (ArmFault, CameraFrameError) as exc:
                return f"{late}; and no fresh observation: {exc}"
            return late
        _, violation = self.arm.plan_target(delta_m, yaw_delta_rad)
        return violation or self.composer.problem(time.time_ns())

    def apply_action(self, action: np.ndarray, yaw_delta_rad: float) -> MultiViewObservation:
        step = self.gate.step_id + 1
        try:
            self.arm.step(action[:3], yaw_delta_rad, gripper_open=bool(action[3] >= 0.5))
            return self._observation(step)
        except (ArmFault, CameraFrameError) as exc:
            status = self._fault(exc)
        try:
            return self._observation(step, status=status)
        except (ArmFault, CameraFrameError) as exc:     # no state or no frames: the last message, marked done
            msg = self.last_msg
            msg.step_id, msg.done, msg.status = step, True, f"{status}; observation unavailable: {exc}"
            return msg

    def close(self) -> None:
        if getattr(self, "_camera_thread", None) is not None:
            self._stop.set()
            self._camera_thread.join(timeout=2.0)
            self._camera_executor.shutdown()
            self._camera_node.destroy_node()
            self._camera_thread = None


def main(argv=None) -> int:
    try:
        return run_node(FrankaDriverNode, argv)
    except (ValueError, ConnectionError, ArmFault) as exc:   # no robot address, no answer, libfranka refused
        print(f"franka_driver_node: refusing to start: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
