"""reward_node: the Recognize stage (paper §3.2) on the graph — generates gated reward programs, publishes rewards.

Service ``~/generate`` (GenerateReward): task -> plan + program + gate report (robohorizon_nodes.recognize),
gated on expert demos (``demo_store`` or freshly recorded); with ``activate`` the accepted program becomes the
one that rates observations. Plans, programs and reports are saved under ``run_dir/<task>/``.
Subscribes ``observation`` (MultiViewObservation); publishes ``reward`` (StepReward, same step id) for every
observation of the active program's task. Parameters: ``run_dir``, ``demo_store``, ``task`` +
``generate_on_start``, and the ``recognize`` config section (``preset``, default none, and every
RecognizeConfig field, ros/params.py; e.g. ``-p gate_demos:=3``, ``-p stage_bonus:=4.0``). A request's
backend/model/base_url/max_attempts, when given, override those parameters for that request.
On a driver without task state (a real robot) no program can rate an observation: the node says once what such a
run needs (recognize/success_key.py); with ``success_key:=true`` it rates steps by a person's success key instead
(service ``~/success``, std_srvs/Trigger: the current episode succeeded).
"""

from __future__ import annotations

import sys
from pathlib import Path

from rclpy.node import Node
from std_srvs.srv import Trigger

from robohorizon_msgs.msg import MultiViewObservation, StepReward
from robohorizon_msgs.srv import GenerateReward
from robohorizon_nodes import graph_names
from robohorizon_nodes.config import ConfigError, with_overrides
from robohorizon_nodes.recognize.sandbox import RewardProgramSession, SandboxError
from robohorizon_nodes.recognize.service import RewardService, save_generation
from robohorizon_nodes.recognize.success_key import HARDWARE_REWARD_HELP, PROGRAM_ID, SuccessKey
from robohorizon_nodes.ros import qos
from robohorizon_nodes.ros.node_main import run_node
from robohorizon_nodes.ros.params import declare_node_parameters, declare_section


class RewardNode(Node):
    def __init__(self, **kwargs):
        super().__init__("reward_node", namespace=kwargs.pop("namespace", graph_names.DEFAULT_NAMESPACE), **kwargs)
        self.cfg = declare_section(self, "recognize", default_preset="")
        p = declare_node_parameters(self, {"run_dir": "runs/reward", "demo_store": "", "task": "",
                                           "generate_on_start": False, "success_key": False})
        self.run_dir = Path(p["run_dir"])
        self.demo_store = p["demo_store"]
        self.session: RewardProgramSession | None = None
        self.active: dict = {}

        self.reward_pub = self.create_publisher(StepReward, graph_names.REWARD_TOPIC, qos.LOCKSTEP)
        self.create_subscription(MultiViewObservation, graph_names.OBSERVATION_TOPIC, self.on_observation, qos.LOCKSTEP)
        self.create_service(GenerateReward, graph_names.GENERATE_REWARD_SERVICE, self.on_generate)
        self.success_key = SuccessKey() if p["success_key"] else None
        self.warned_no_state = False
        self.create_service(Trigger, "~/success", self.on_success_key)
        self.get_logger().info(f"reward_node ready: backend={self.cfg.backend} run_dir={self.run_dir}")
        if p["task"] and p["generate_on_start"]:
            response = self.on_generate(GenerateReward.Request(task=p["task"], activate=True),
                                        GenerateReward.Response())
            self.get_logger().info(response.message)

    def _demos(self, task: str, count: int) -> list:
        if self.demo_store:
            from robohorizon_nodes.data.episode_store import EpisodeStore

            store = EpisodeStore(self.demo_store, create=False)
            demos = store.episodes_of(task, limit=count)
            if demos:
                return demos
        from robohorizon_nodes.recognize.label import record_gate_demos

        return record_gate_demos(task, count, self.cfg.demo_resolution_px)

    def on_generate(self, request: GenerateReward.Request, response: GenerateReward.Response):
        from robohorizon_nodes.sim.tasks import UnknownTaskError, make_task

        try:
            spec = make_task(request.task).spec
        except UnknownTaskError as exc:
            response.ok, response.message = False, str(exc)
            return response
        overrides = {k: v for k, v in (("backend", request.backend), ("model", request.model),
                                       ("base_url", request.base_url),
                                       ("max_attempts", int(request.max_attempts))) if v}
        try:
            cfg = with_overrides(self.cfg, overrides, where="GenerateReward request")
        except ConfigError as exc:
            response.ok, response.message = False, str(exc)
            return response
        result = RewardService(cfg).generate(spec, self._demos(spec.name, cfg.gate_demos))
        saved = save_generation(result, self.run_dir)
        report = result.report
        response.ok = result.ok
        response.plan, response.program = result.plan, result.last_source
        response.gate_report = report.dumps()
        response.backend_used, response.attempts = report.backend, len(report.attempts)
        response.program_sha256 = result.program.sha256 if result.ok else ""
        last = report.attempts[-1] if report.attempts else None
        verdict = "accepted" if result.ok else f"rejected ({last.check}: {last.reason})" if last else report.error
        response.message = f"{spec.name}: {verdict} after {len(report.attempts)} attempt(s); saved to {saved}"
        if result.ok and request.activate:
            self._activate(spec, result.program)
            response.message += "; active"
        return response

    def _activate(self, spec, program) -> None:
        if self.session is not None:
            self.session.close()
        self.session = RewardProgramSession(program.source, cpu_seconds=self.cfg.cpu_seconds,
                                            memory_mb=self.cfg.memory_mb, timeout_s=self.cfg.timeout_s)
        self.active = {"task": spec.name, "sha256": program.sha256, "num_stages": len(spec.stages)}

    def on_success_key(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        if self.success_key is None:
            response.success, response.message = False, "success key off: start reward_node with -p success_key:=true"
        else:
            response.success, response.message = self.success_key.press()
        self.get_logger().info(f"success key: {response.message}")
        return response

    def _rate_without_state(self, msg: MultiViewObservation) -> None:
        if not self.warned_no_state:
            self.warned_no_state = True
            service = f"{self.get_fully_qualified_name()}/success"
            self.get_logger().warning(HARDWARE_REWARD_HELP.format(episode=msg.episode_id, step=msg.step_id,
                                                                  service=service))
        if self.success_key is not None:
            value, stage = self.success_key.observe(msg.episode_id, msg.step_id)
            self._publish(msg, value, stage, num_stages=1, program=PROGRAM_ID)

    def _publish(self, msg: MultiViewObservation, value: float, stage: int, num_stages: int, program: str) -> None:
        out = StepReward()
        out.header = msg.header
        out.episode_id, out.step_id = msg.episode_id, msg.step_id
        out.reward, out.stage = float(value), int(stage)
        out.num_stages, out.program_sha256 = num_stages, program
        self.reward_pub.publish(out)

    def on_observation(self, msg: MultiViewObservation) -> None:
        if not msg.state_names:
            self._rate_without_state(msg)
            return
        if self.session is None or msg.task != self.active["task"]:
            return
        try:
            value, stage = self.session.evaluate(msg.state_names, msg.state_values)
        except SandboxError as exc:
            self.get_logger().warning(f"step {msg.step_id}: reward program failed: {exc}")
            return
        self._publish(msg, value, stage, num_stages=self.active["num_stages"], program=self.active["sha256"])

    def close(self) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None


def main(argv=None) -> int:
    return run_node(RewardNode, argv)


if __name__ == "__main__":
    sys.exit(main())
