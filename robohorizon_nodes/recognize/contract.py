"""The reward-program contract: what every backend (LLM or plan compiler) must hand the gate.

A reward program is Python source that defines

    def reward(state) -> tuple[float, int]:
        ...
        return total_reward, completed_stages

called once per control step. ``total_reward`` is a finite number: small *stepwise* rewards that grow as the
robot gets closer to finishing the current stage, plus a large *staged* reward per completed stage (paper §3.2,
Appendix "Data Flow for Stage 2"). ``completed_stages`` is an int in ``0 .. len(spec.stages)``: how many of the
task's stages, in plan order, are done.

``state`` is a read-only accessor over the privileged task-state dict (names and units in the task spec's
``state_interface``; never an input to the policy):

    state["gripper.x"]        -> float   one named value (metres, radians, or 0/1 for predicates)
    state.pos("phone")        -> np.ndarray (3,)  ``phone.x|y|z`` in metres, world frame
    state.flag("grasped.phone") -> bool  a predicate, true when its value is >= 0.5

Names written as string literals are checked against the interface before anything runs; a computed name
(e.g. a helper's parameter) is checked by the accessor when it runs, and an unknown one rejects the program.
The program gets ``np`` (a restricted NumPy namespace: :data:`NUMPY_NAMES`, ``np.linalg.norm``), ``math`` and
the builtins in :data:`BUILTIN_NAMES`; nothing else. No imports, no names or attributes starting with ``_``,
no I/O, no ``while`` loops, ``for`` only over ``range()`` with literal bounds or literal sequences.
Top-level statements may only define functions (``reward`` and helpers) and immutable constants (numbers,
strings, tuples of them): a reward depends on the state alone, never on earlier calls. Each call must be cheap
(the gate's per-call CPU budget; it runs at every control step).
"""

from __future__ import annotations

import dataclasses
import hashlib
import re
from typing import Iterable

REWARD_FUNCTION = "reward"

# The restricted namespaces the sandbox provides; the gate rejects anything else by name.
NUMPY_NAMES = (
    "abs", "absolute", "amax", "amin", "arctan2", "array", "asarray", "clip", "cos", "dot", "e", "exp",
    "float32", "float64", "hypot", "isfinite", "linalg", "log", "log1p", "max", "maximum", "mean", "min",
    "minimum", "ones", "pi", "round", "sign", "sin", "sqrt", "square", "sum", "tanh", "where", "zeros",
)
NUMPY_LINALG_NAMES = ("norm",)
MATH_NAMES = (
    "acos", "asin", "atan", "atan2", "ceil", "cos", "degrees", "e", "exp", "fabs", "floor", "hypot", "inf",
    "isfinite", "log", "log1p", "pi", "radians", "sin", "sqrt", "tan", "tanh",
)
BUILTIN_NAMES = (
    "abs", "all", "any", "bool", "dict", "enumerate", "float", "int", "len", "list", "max", "min", "range",
    "round", "sum", "tuple", "zip", "True", "False", "None",
)
# Attributes allowed on values (arrays, lists, the state accessor).
VALUE_ATTRIBUTES = (
    "all", "any", "append", "argmax", "argmin", "astype", "clip", "copy", "dot", "flag", "item", "max",
    "mean", "min", "ndim", "pos", "prod", "reshape", "shape", "size", "std", "sum", "T", "tolist",
)
STATE_METHODS = ("pos", "flag")
# Named so the rejection reason can say why, not just "unknown name".
FORBIDDEN_NAMES = (
    "exec", "eval", "open", "getattr", "setattr", "delattr", "globals", "locals", "compile", "__import__",
    "vars", "dir", "input", "breakpoint", "help", "memoryview", "type", "object", "super", "classmethod",
    "staticmethod", "property", "id", "hasattr", "print", "exit", "quit", "os", "sys", "subprocess",
)

_CODE_BLOCK = re.compile(r"```[ \t]*([A-Za-z0-9_+-]*)[ \t]*\n(.*?)```", re.DOTALL)
_UNCLOSED_BLOCK = re.compile(r"```[ \t]*[A-Za-z0-9_+-]*[ \t]*\n(.*)", re.DOTALL)


@dataclasses.dataclass(frozen=True)
class RewardProgram:
    """Source of one reward program and where it came from."""

    source: str
    backend: str = ""
    model: str = ""

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.source.encode()).hexdigest()


class NoCodeBlockError(ValueError):
    """The response holds no code block defining ``reward``."""


def extract_program_source(response: str) -> str:
    """The code block of an LLM answer that defines ``reward`` (the prompt asks for code in blocks).

    Falls back to an unclosed last block (an answer cut off by the token limit), then to the whole answer when
    it has no fences at all but defines ``reward``.
    """
    defines_reward = re.compile(rf"^def\s+{REWARD_FUNCTION}\s*\(", re.MULTILINE)
    blocks = [body for lang, body in _CODE_BLOCK.findall(response) if lang.lower() in ("", "py") or
              lang.lower().startswith("python")]
    for body in blocks:
        if defines_reward.search(body):
            return body.strip("\n") + "\n"
    # An answer cut off by the token limit leaves its last block unclosed; take it (the gate will say why).
    unclosed = _UNCLOSED_BLOCK.search(response[response.rfind("```"):]) if response.count("```") % 2 else None
    if unclosed and defines_reward.search(unclosed.group(1)):
        return unclosed.group(1).strip("\n") + "\n"
    if not blocks and "```" not in response and defines_reward.search(response):
        return response.strip("\n") + "\n"
    if blocks:
        raise NoCodeBlockError(f"no code block defines `def {REWARD_FUNCTION}(state)`")
    raise NoCodeBlockError("the answer has no ```python code block")


def position_entities(state_names: Iterable[str]) -> tuple[str, ...]:
    """Entities with ``<name>.x|y|z`` in the interface, i.e. valid arguments of ``state.pos``."""
    names = set(state_names)
    return tuple(sorted(n[:-2] for n in names
                        if n.endswith(".x") and f"{n[:-2]}.y" in names and f"{n[:-2]}.z" in names))
