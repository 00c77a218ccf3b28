"""The ``recognize`` config section: which backend writes reward programs, and the gate's limits.

Loaded from ``config/recognize.yaml`` (presets ``cpu``, ``paper``, ``local_llm``)::

    cfg = load_section("recognize", overrides={"backend": "openai", "base_url": "http://127.0.0.1:8000/v1"})
"""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path

from robohorizon_nodes.config import register_section, require

BACKENDS = ("offline", "openai")
# Where a run's rewards come from (the results table's reward column):
#   staged   the backend's gated program as written: stepwise reward + a bonus per completed stage (the paper)
#   stepwise the same gated program with its stage bonuses taken off (paper §4, "SPA-driven baselines" with the
#            LLM's stepwise reward but no staged reward); needs the program to name its bonus STAGE_BONUS
#   manual   rewards written by hand per task in MV-MWM's style (config/rewards/manual/<task>.py; "w/o LLM")
#   sparse   1 when the task succeeds, else 0
REWARD_VARIANTS = ("staged", "stepwise", "manual", "sparse")


@register_section("recognize")
@dataclasses.dataclass
class RecognizeConfig:
    # "offline" (the plan compiler: deterministic, no key, no network) | "openai" (any compatible server)
    backend: str = "offline"
    reward_variant: str = "staged"        # staged | stepwise | manual | sparse (REWARD_VARIANTS above); every one gated
    base_url: str = ""                    # OpenAI-compatible endpoint, e.g. http://127.0.0.1:8000/v1; "" = api.openai.com
    model: str = "gpt-4o"                 # chat model name sent to the endpoint; the paper found only GPT-4o reliable
    api_key_env: str = "OPENAI_API_KEY"   # env var holding the key (local servers accept any non-empty key)
    max_attempts: int = 3                 # programs asked for per task before giving up (Eureka-style retries)
    cache_dir: str = "~/.cache/robohorizon/recognize"   # responses keyed by (backend, model, prompt hash)
    cpu_seconds: int = 5                  # RLIMIT_CPU of the sandbox child
    memory_mb: int = 512                  # RLIMIT_AS of the sandbox child (python + numpy map ~100 MB)
    timeout_s: float = 20.0               # wall-clock limit of one sandbox call
    temperature: float = 0.0
    request_timeout_s: float = 600.0      # one chat completion (local CPU models are slow)
    max_tokens: int = 1500
    max_loop_bound: int = 100             # largest literal range() bound a program may loop over
    # plan compiler: staged reward per completed stage (the paper's example pays 4-5 per finished stage, ~1-2
    # for shaping)
    stage_bonus: float = 5.0
    # plan compiler: distance at which the approach reward falls to 1/e; workspace distances are 0.1-0.5 m, and
    # 0.1 left transport stages flat (seen in --check plots)
    reach_scale_m: float = 0.25
    joint_scale: float = 0.5              # plan compiler: joint error (rad or m) at which its reward falls to 1/e
    min_return_rise: float = 1.0          # gate: the return at a demo's end must exceed its start by this much
    # gate: consecutive steps completed stages may drop and recover (a falling object: in put_rubbish_in_bin the
    # released rubbish falls for 3 steps, measured over 5 demos)
    max_stage_dip_steps: int = 5
    min_stage_agreement: float = 0.8      # gate: share of demo steps (80%) where stages match the episode's stage column
    # gate: CPU time per reward() call, measured in the sandbox on the demos (it runs at every control step,
    # and the compiler's programs take a median of 0.004-0.008 ms, at most 0.22 ms); a median or a single call
    # over budget rejects the program with the measured figure.
    call_budget_median_ms: float = 1.0
    call_budget_max_ms: float = 20.0
    gate_demos: int = 2                   # expert demos recorded to gate a program when none are given
    demo_resolution_px: int = 16          # those demos' camera size: the gate reads only the task state

    def validate(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {self.backend!r}")
        if self.reward_variant not in REWARD_VARIANTS:
            raise ValueError(f"reward_variant must be one of {REWARD_VARIANTS}, got {self.reward_variant!r}")
        require(self, ("max_attempts", "cpu_seconds", "memory_mb", "max_loop_bound", "gate_demos", "demo_resolution_px"),
                at_least=1)
        if self.timeout_s <= 0 or self.request_timeout_s <= 0:
            raise ValueError("timeout_s and request_timeout_s must be positive")
        if not 0.0 < self.call_budget_median_ms <= self.call_budget_max_ms:
            raise ValueError(f"call_budget_median_ms must be positive and at most call_budget_max_ms, got "
                             f"{self.call_budget_median_ms} and {self.call_budget_max_ms}")
        if not 0.0 <= self.min_stage_agreement <= 1.0:
            raise ValueError(f"min_stage_agreement must be within [0, 1], got {self.min_stage_agreement}")
        if self.stage_bonus <= 1.0:
            # The stepwise reward of a stage lies in [0, 1]; a bonus above 1 makes finishing a stage always pay.
            raise ValueError(f"stage_bonus must exceed 1.0 (the stepwise reward's maximum), got {self.stage_bonus}")

    @property
    def cache_path(self) -> Path:
        return Path(os.path.expanduser(self.cache_dir))
