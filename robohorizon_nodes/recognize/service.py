"""The reward service (paper §3.2 + a gate): task -> plan (Stage 1) -> program (Stage 2) -> gate -> retry.

    service = RewardService(load_section("recognize"))
    result = service.generate(spec, demos)          # demos: Episodes or DemoTraces of the expert
    result.program.source, result.plan, result.report.to_json()

A rejected program is sent back to the model with the gate's reason (``config/prompts/reward_feedback.txt``),
up to ``max_attempts`` programs, Eureka-style. A deterministic backend (the plan compiler) is asked once: asking
again would give the same program. With ``reward_variant`` stepwise the accepted program's stage bonuses are taken
off (:mod:`.stepwise`) and the result gated again; manual and sparse programs come from
:class:`~.hand_rewards.HandWrittenRewardBackend` (``make_backend``).
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any, Sequence

from robohorizon_nodes.recognize import prompts
from robohorizon_nodes.recognize.backends import BackendError, RewardBackend, make_backend
from robohorizon_nodes.config import loaded_unless_given
from robohorizon_nodes.recognize.config import RecognizeConfig
from robohorizon_nodes.recognize.contract import NoCodeBlockError, RewardProgram, extract_program_source
from robohorizon_nodes.recognize.gate import RewardProgramGate
from robohorizon_nodes.recognize.stepwise import without_stage_bonus


@dataclasses.dataclass
class AttemptReport:
    attempt: int                   # 1-based
    accepted: bool
    check: str                     # first failed check ("answer", "parse", "static", "sandbox", "demos") or "passed"
    reason: str
    program_sha256: str
    llm_seconds: float
    gate_seconds: float
    cached: bool
    demos: list[dict] = dataclasses.field(default_factory=list)
    program: str = ""


@dataclasses.dataclass
class GateReport:
    """Every attempt for one task; JSON-serialisable with :meth:`to_json`."""

    task: str
    backend: str
    model: str
    accepted: bool = False
    accepted_attempt: int | None = None
    plan_seconds: float = 0.0
    attempts: list[AttemptReport] = dataclasses.field(default_factory=list)
    error: str = ""                # a backend failure that ended the run early

    def to_json(self) -> dict:
        return dataclasses.asdict(self)

    def dumps(self) -> str:
        return json.dumps(self.to_json(), indent=2)


@dataclasses.dataclass
class RewardGeneration:
    task: str
    plan: str
    program: RewardProgram | None           # the accepted program, or None
    last_source: str                        # the accepted program or the last rejected one
    report: GateReport
    messages: list[dict]                    # the whole Stage-2 conversation

    @property
    def ok(self) -> bool:
        return self.program is not None


class RewardService:
    def __init__(self, cfg: RecognizeConfig | None = None, backend: RewardBackend | None = None):
        self.cfg = loaded_unless_given("recognize", cfg)
        self._backend = backend

    def backend_for(self, spec: Any) -> RewardBackend:
        return self._backend or make_backend(self.cfg, spec)

    def generate(self, spec: Any, demos: Sequence[Any] = (), max_attempts: int | None = None) -> RewardGeneration:
        backend = self.backend_for(spec)
        gate = RewardProgramGate.for_task(spec, demos, self.cfg)
        report = GateReport(spec.name, backend.name, backend.model)
        attempts = max_attempts or self.cfg.max_attempts
        plan, messages, last_source = "", [], ""
        try:
            start = time.monotonic()
            plan = backend.complete("plan", prompts.plan_descriptor_messages(spec)).strip()
            report.plan_seconds = time.monotonic() - start
            messages = prompts.reward_generator_messages(spec, plan)
            for attempt in range(1, attempts + 1):
                start = time.monotonic()
                answer = backend.complete("reward", messages)
                llm_seconds = time.monotonic() - start
                cached = bool(getattr(backend, "last_was_cached", False))
                try:
                    source = extract_program_source(answer)
                except NoCodeBlockError as exc:
                    entry = AttemptReport(attempt, False, "answer", str(exc), "", llm_seconds, 0.0, cached)
                    source = ""
                else:
                    last_source = source
                    verdict = gate.check(source)
                    entry = AttemptReport(attempt, verdict.accepted, verdict.check, verdict.reason,
                                          verdict.program_sha256, llm_seconds, verdict.seconds, cached,
                                          verdict.demos, source)
                report.attempts.append(entry)
                if entry.accepted and self.cfg.reward_variant == "stepwise":
                    entry = self._without_stage_bonus(gate, entry)
                    report.attempts[-1] = entry
                    source = entry.program or source
                if entry.accepted:
                    report.accepted, report.accepted_attempt = True, attempt
                    program = RewardProgram(source, backend.name, backend.model)
                    return RewardGeneration(spec.name, plan, program, source, report, messages)
                if entry.check == "stepwise":
                    break
                if backend.deterministic:
                    break
                messages = messages + [{"role": "assistant", "content": answer},
                                       prompts.feedback_message(entry.check, entry.reason)]
        except BackendError as exc:
            report.error = str(exc)
        return RewardGeneration(spec.name, plan, None, last_source, report, messages)


    def _without_stage_bonus(self, gate: RewardProgramGate, staged: AttemptReport) -> AttemptReport:
        """The accepted staged program's stepwise part (``reward_variant`` stepwise), checked again by the gate
        with ``min_return_rise`` 0: a stepwise reward in [0, 1] need not rise by a whole bonus over a demo."""
        try:
            source = without_stage_bonus(staged.program)
        except ValueError as exc:
            return dataclasses.replace(staged, accepted=False, check="stepwise", reason=str(exc))
        relaxed = RewardProgramGate(gate.state_names, gate.num_stages, gate.demos,
                                    dataclasses.replace(self.cfg, min_return_rise=0.0))
        verdict = relaxed.check(source)
        reason = f"staged program {staged.program_sha256[:12]} passed; without its stage bonuses: {verdict.reason}"
        return dataclasses.replace(staged, accepted=verdict.accepted, check=verdict.check, reason=reason,
                                   program_sha256=verdict.program_sha256, demos=verdict.demos, program=source,
                                   gate_seconds=staged.gate_seconds + verdict.seconds)


def save_generation(result: RewardGeneration, directory: str | Path) -> Path:
    """Write ``plan.txt``, ``reward_program.py`` and ``gate_report.json`` under ``directory/<task>/``."""
    out = Path(directory) / result.task
    out.mkdir(parents=True, exist_ok=True)
    (out / "plan.txt").write_text(result.plan + "\n")
    (out / "reward_program.py").write_text(result.last_source)
    (out / "gate_report.json").write_text(result.report.dumps() + "\n")
    (out / "conversation.json").write_text(json.dumps(result.messages, indent=1, ensure_ascii=False) + "\n")
    return out
