"""Who writes the plan and the reward program: one interface, two backends (paper §3.2 uses GPT-4o).

``complete(purpose, messages) -> str`` answers one chat; ``purpose`` is ``"plan"`` (Stage 1) or ``"reward"``
(Stage 2, including retries with the gate's feedback in ``messages``).

- :class:`OpenAIChatBackend` — any OpenAI-compatible chat endpoint through the ``openai`` client (api.openai.com,
  ``python -m llama_cpp.server``, vLLM, ...): base URL, model and key from config / the environment.
- :class:`PlanCompilerBackend` — the offline plan compiler (:mod:`.compiler`); deterministic, no network.
- :class:`CachedBackend` — wraps a network backend with the on-disk :class:`~.cache.ResponseCache`; a cached
  answer never touches the network (the client is not even built).
"""

from __future__ import annotations

import os
from typing import Any, Protocol, Sequence
from urllib.parse import urlparse

from robohorizon_nodes.recognize.cache import ResponseCache
from robohorizon_nodes.recognize.compiler import compile_plan, compile_reward_program
from robohorizon_nodes.config import loaded_unless_given
from robohorizon_nodes.recognize.config import RecognizeConfig

PURPOSES = ("plan", "reward")


class BackendError(RuntimeError):
    """The backend could not answer (no key, server down, empty answer)."""


class RewardBackend(Protocol):
    name: str                # identifies the backend in caches and reports
    model: str
    deterministic: bool      # True: asking again gives the same answer, so retrying is pointless

    def complete(self, purpose: str, messages: Sequence[dict]) -> str: ...


class PlanCompilerBackend:
    """Answers Stage 1 and Stage 2 from the task spec itself, ignoring the prompt text."""

    name = "offline"
    model = "plan-compiler"
    deterministic = True

    def __init__(self, spec: Any, cfg: RecognizeConfig | None = None):
        self.spec, self.cfg = spec, loaded_unless_given("recognize", cfg)

    def complete(self, purpose: str, messages: Sequence[dict]) -> str:
        if purpose == "plan":
            return compile_plan(self.spec)
        if purpose == "reward":
            return "```python\n" + compile_reward_program(self.spec, self.cfg) + "```\n"
        raise ValueError(f"purpose must be one of {PURPOSES}, got {purpose!r}")


def _is_loopback(url: str) -> bool:
    host = urlparse(url).hostname or ""
    return host in ("127.0.0.1", "localhost", "::1")


class OpenAIChatBackend:
    """A chat model behind an OpenAI-compatible ``/v1/chat/completions`` endpoint."""

    deterministic = False

    def __init__(self, cfg: RecognizeConfig):
        self.cfg = cfg
        self.model = cfg.model
        # An empty base_url falls back to $OPENAI_BASE_URL, as the openai client itself does, then to OpenAI.
        self.base_url = cfg.base_url or os.environ.get("OPENAI_BASE_URL", "") or "https://api.openai.com/v1"
        self.name = f"openai@{self.base_url}"
        self._client = None

    def _api_key(self) -> str:
        key = os.environ.get(self.cfg.api_key_env, "")
        if key:
            return key
        if _is_loopback(self.base_url):
            return "local-server-needs-no-key"     # local servers accept any non-empty key
        raise BackendError(f"no API key: set ${self.cfg.api_key_env} (any non-empty value for a local server) "
                           f"or choose the offline backend")

    def client(self):
        if self._client is None:
            import openai

            self._client = openai.OpenAI(base_url=self.base_url, api_key=self._api_key(),
                                         timeout=self.cfg.request_timeout_s, max_retries=1)
        return self._client

    @property
    def sampling(self) -> dict:
        """The settings besides the prompt that change the answer (part of the cache key)."""
        return {"temperature": self.cfg.temperature, "max_tokens": self.cfg.max_tokens}

    def complete(self, purpose: str, messages: Sequence[dict]) -> str:
        import openai

        try:
            response = self.client().chat.completions.create(
                model=self.model, messages=list(messages), temperature=self.cfg.temperature,
                max_tokens=self.cfg.max_tokens)
        except openai.OpenAIError as exc:
            raise BackendError(f"{self.base_url} ({self.model}): {type(exc).__name__}: {exc}") from exc
        content = response.choices[0].message.content if response.choices else None
        if not content:
            raise BackendError(f"{self.base_url} ({self.model}) returned an empty answer")
        return content


class CachedBackend:
    """Answers from the on-disk cache when it can; otherwise asks ``inner`` and stores the answer."""

    def __init__(self, inner: RewardBackend, cache: ResponseCache):
        self.inner, self.cache = inner, cache
        self.name, self.model, self.deterministic = inner.name, inner.model, inner.deterministic
        self.last_was_cached = False

    def complete(self, purpose: str, messages: Sequence[dict]) -> str:
        sampling = getattr(self.inner, "sampling", None)
        hit = self.cache.get(self.name, self.model, messages, sampling)
        self.last_was_cached = hit is not None
        if hit is not None:
            return hit
        answer = self.inner.complete(purpose, messages)
        self.cache.put(self.name, self.model, messages, answer, sampling)
        return answer


def offline_backend(cfg: RecognizeConfig, spec: Any) -> RewardBackend:
    """The backend that needs no network: the hand-written programs for ``reward_variant`` manual / sparse, else
    the plan compiler."""
    from robohorizon_nodes.recognize.hand_rewards import HAND_WRITTEN_VARIANTS, HandWrittenRewardBackend  # noqa: PLC0415

    if cfg.reward_variant in HAND_WRITTEN_VARIANTS:
        return HandWrittenRewardBackend(spec, cfg.reward_variant)
    return PlanCompilerBackend(spec, cfg)


def make_backend(cfg: RecognizeConfig, spec: Any) -> RewardBackend:
    """The configured backend; network backends come wrapped in the response cache. ``reward_variant`` manual or
    sparse means no LLM at all, whatever ``backend`` says."""
    if cfg.backend == "offline" or cfg.reward_variant in ("manual", "sparse"):
        return offline_backend(cfg, spec)
    if cfg.backend == "openai":
        return CachedBackend(OpenAIChatBackend(cfg), ResponseCache(cfg.cache_path))
    raise ValueError(f"unknown backend {cfg.backend!r}")
