"""The reward-program gate (paper §3.2, made safe): every program from every backend passes it before use.

Checks, in order, each rejection carrying a reason an LLM can act on (the service feeds it back):

1. ``parse``   — the source is valid Python.
2. ``static``  — an AST allow-list (:mod:`robohorizon_nodes.recognize.contract`): only function and constant
   definitions at top level, a ``reward(state)`` with one parameter, no imports, no ``while``, ``for`` only over
   ``range()`` with literal bounds or literal sequences, no lambda/try/with/class/global, no names or
   attributes starting with ``_``, no exec/eval/open/getattr/... , ``np``/``math`` attributes from the
   allow-list only, and every task-state name written as a string literal must be in the task's interface
   (a computed name, e.g. a helper's parameter, is checked by the accessor when it runs: the sandbox holds
   only documented names). Top-level names and default arguments hold only immutable constants: nothing may
   keep state between calls.
3. ``sandbox`` — run at every step of every demo in one resource-limited child process
   (:mod:`robohorizon_nodes.recognize.sandbox`): no exception, ``(float, int)`` returned; every step called
   again in a shuffled order answers the same (no state between calls); CPU time per call within
   ``call_budget_median_ms`` (median) and ``call_budget_max_ms`` (any one call), measured figures in the reason.
4. ``demos``   — on the expert demos: finite everywhere, ``0 <= completed_stages <= N``, completed stages
   switch on in plan order (non-decreasing, except dips of at most ``max_stage_dip_steps`` consecutive steps
   that recover — a stateless program cannot tell "released and falling into the bin" from "not yet grasped"),
   reach ``N`` at the end of each successful demo, the reward at a demo's end exceeds its start by
   ``min_return_rise`` (the return rises over a demo), and, where the demo carries its ground-truth ``stage``
   column, the program's stages (running maximum) match it on at least ``min_stage_agreement`` of the steps
   (so stage bonuses fire where the expert really finished each stage, not all at once at the end).
"""

from __future__ import annotations

import ast
import dataclasses
import time
import warnings
from typing import Any, Sequence

import numpy as np

from robohorizon_nodes.recognize import contract
from robohorizon_nodes.config import loaded_unless_given
from robohorizon_nodes.recognize.config import RecognizeConfig
from robohorizon_nodes.recognize.sandbox import SandboxResult, run_reward_program

_RECHECK_SEED = 0        # the shuffled second pass is the same for every run: verdicts are reproducible


@dataclasses.dataclass
class DemoTrace:
    """The task-state trace of one expert demo: values (T, S) named by ``state_names``."""

    state_names: tuple[str, ...]
    state: np.ndarray
    success: bool
    true_stage: np.ndarray | None = None      # the episode's ground-truth ``stage`` column, (T,)
    name: str = ""

    @classmethod
    def from_episode(cls, episode: Any, name: str = "") -> "DemoTrace":
        return cls(tuple(episode.state_names), np.asarray(episode.state, np.float64), bool(episode.succeeded),
                   np.asarray(episode.stage, np.int64), name or f"{episode.task}/seed{episode.seed}")


def as_trace(demo: Any) -> DemoTrace:
    return demo if isinstance(demo, DemoTrace) else DemoTrace.from_episode(demo)


@dataclasses.dataclass
class GateVerdict:
    """One program's result. ``check`` names the first check that failed ("parse", "static", "sandbox",
    "demos") or is "passed"; ``demos`` summarises each demo (JSON-serialisable)."""

    accepted: bool
    check: str
    reason: str
    program_sha256: str
    seconds: float
    demos: list[dict] = dataclasses.field(default_factory=list)
    rewards: list[np.ndarray] = dataclasses.field(default_factory=list, repr=False)
    stages: list[np.ndarray] = dataclasses.field(default_factory=list, repr=False)
    call_cpu_s: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0), repr=False)  # every call

    def to_json(self) -> dict:
        d = dataclasses.asdict(self)
        for name in ("rewards", "stages", "call_cpu_s"):
            d.pop(name)
        return d


# ---- static checks ------------------------------------------------------------------------------------------

_ALLOWED_NODES = (
    ast.Module, ast.FunctionDef, ast.arguments, ast.arg, ast.Return, ast.Assign, ast.AugAssign, ast.AnnAssign,
    ast.If, ast.For, ast.Break, ast.Continue, ast.Pass, ast.Expr, ast.BoolOp, ast.BinOp, ast.UnaryOp,
    ast.Compare, ast.IfExp, ast.Call, ast.keyword, ast.Constant, ast.Name, ast.Attribute, ast.Subscript,
    ast.Slice, ast.Tuple, ast.List, ast.Dict, ast.ListComp, ast.GeneratorExp, ast.comprehension,
    ast.JoinedStr, ast.FormattedValue, ast.Load, ast.Store, ast.expr_context,
    ast.operator, ast.unaryop, ast.cmpop, ast.boolop,
)
# Friendlier words for the constructs a model is most likely to try.
_WHY_NOT = {
    ast.Import: "imports are not allowed (np and math are provided)",
    ast.ImportFrom: "imports are not allowed (np and math are provided)",
    ast.While: "while loops are not allowed (use for over range() with a literal bound)",
    ast.Lambda: "lambda is not allowed (define a function with def)",
    ast.Try: "try/except is not allowed (a reward program must not raise)",
    ast.Raise: "raise is not allowed",
    ast.With: "with-statements are not allowed (no I/O)",
    ast.ClassDef: "classes are not allowed",
    ast.Global: "global is not allowed", ast.Nonlocal: "nonlocal is not allowed",
    ast.Delete: "del is not allowed",
    ast.AsyncFunctionDef: "async functions are not allowed",
    ast.Yield: "generators (yield) are not allowed", ast.YieldFrom: "generators (yield) are not allowed",
    ast.NamedExpr: "the walrus operator is not allowed",
    ast.Starred: "star-unpacking is not allowed",
    ast.SetComp: "set comprehensions are not allowed", ast.DictComp: "dict comprehensions are not allowed",
    ast.Assert: "assert is not allowed",
}


class ProgramRejected(Exception):
    def __init__(self, check: str, reason: str):
        super().__init__(reason)
        self.check, self.reason = check, reason


def _line(node: ast.AST) -> str:
    return f" (line {getattr(node, 'lineno', '?')})"


def _literal_int(node: ast.AST) -> int | None:
    if isinstance(node, ast.Constant) and type(node.value) is int:
        return node.value
    if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub):
        inner = _literal_int(node.operand)
        return None if inner is None else -inner
    return None


_CONSTANT_ATTRIBUTES = {("math", "pi"), ("math", "e"), ("math", "inf"), ("np", "pi"), ("np", "e")}


def _bound_names(target: ast.AST) -> list[str] | None:
    """The names an assignment target binds; None when it stores into anything but plain names."""
    if isinstance(target, ast.Name):
        return [target.id]
    if isinstance(target, ast.Tuple):
        inner = [_bound_names(elt) for elt in target.elts]
        return None if any(n is None for n in inner) else [n for names in inner for n in names]
    return None


def _is_constant(node: ast.AST, constants: set[str]) -> bool:
    """Whether ``node`` always evaluates to an immutable value: literals, tuples of them, arithmetic on them,
    ``math.pi``-like constants, and names bound to such constants earlier at top level."""
    if isinstance(node, ast.Constant):
        return True
    if isinstance(node, ast.Tuple):
        return all(_is_constant(e, constants) for e in node.elts)
    if isinstance(node, ast.UnaryOp):
        return _is_constant(node.operand, constants)
    if isinstance(node, ast.BinOp):
        return _is_constant(node.left, constants) and _is_constant(node.right, constants)
    if isinstance(node, ast.Name):
        return node.id in constants
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        return (node.value.id, node.attr) in _CONSTANT_ATTRIBUTES
    return False


class _StaticChecker(ast.NodeVisitor):
    def __init__(self, state_names: Sequence[str], max_loop_bound: int):
        self.state_names = set(state_names)
        self.entities = set(contract.position_entities(state_names))
        self.max_loop_bound = max_loop_bound
        self.defined: set[str] = set()
        self.state_params: set[str] = set()
        # Every violation is collected and reported at once: with a real LLM each retry costs minutes
        # (docs/local_llm.md), so one reason per round trip wastes most of them.
        self.problems: list[str] = []

    def fail(self, node: ast.AST, reason: str) -> None:
        text = reason + _line(node)
        if text not in self.problems:
            self.problems.append(text)

    def raise_if_failed(self, most: int = 6) -> None:
        if self.problems:
            shown = "; ".join(self.problems[:most])
            more = len(self.problems) - most
            raise ProgramRejected("static", shown + (f"; and {more} more" if more > 0 else ""))

    # -- structure
    def check_module(self, tree: ast.Module) -> None:
        for stmt in tree.body:
            docstring = isinstance(stmt, ast.Expr) and isinstance(stmt.value, ast.Constant)
            if not isinstance(stmt, (ast.FunctionDef, ast.Assign, ast.AnnAssign)) and not docstring:
                self.fail(stmt, _WHY_NOT.get(type(stmt), "top level may only define functions and constants, "
                                                         f"found {type(stmt).__name__}"))
        self._check_no_mutable_state(tree)
        functions = {s.name: s for s in tree.body if isinstance(s, ast.FunctionDef)}
        fn = functions.get(contract.REWARD_FUNCTION)
        if fn is None:
            self.problems.append(f"the program must define `def {contract.REWARD_FUNCTION}(state)` at top level")
            self.raise_if_failed()
        a = fn.args
        if (len(a.args) != 1 or a.posonlyargs or a.kwonlyargs or a.vararg or a.kwarg or a.defaults):
            self.fail(fn, f"`{contract.REWARD_FUNCTION}` must take exactly one parameter, the task state")
            self.raise_if_failed()      # the checks below assume the one parameter
        self.state_params.add(a.args[0].arg)
        for node in ast.walk(tree):
            if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
                self.defined.add(node.id)
            elif isinstance(node, ast.arg):
                self.defined.add(node.arg)
            elif isinstance(node, ast.FunctionDef):
                self.defined.add(node.name)
        self.visit(tree)

    def _check_no_mutable_state(self, tree: ast.Module) -> None:
        """A reward must depend on the state alone: anything that outlives a call (a top-level name, a default
        argument) may hold only an immutable constant, or a program could count calls or remember past states."""
        constants: set[str] = set()
        for stmt in tree.body:
            if isinstance(stmt, (ast.Assign, ast.AnnAssign)) and stmt.value is not None:
                targets = stmt.targets if isinstance(stmt, ast.Assign) else [stmt.target]
                bound = [_bound_names(t) for t in targets]
                if all(b is not None for b in bound) and _is_constant(stmt.value, constants):
                    constants.update(n for names in bound for n in names)
                else:
                    shown = ", ".join(f"`{n}`" for names in bound if names for n in names) or "a target"
                    self.fail(stmt, f"top-level {shown} must be an immutable constant (a number, string or tuple "
                                    "of them): no lists, dicts, arrays or calls, a reward must depend on the state "
                                    "alone")
        for node in ast.walk(tree):
            if isinstance(node, ast.FunctionDef):
                for default in (*node.args.defaults, *(d for d in node.args.kw_defaults if d is not None)):
                    if not _is_constant(default, constants):
                        self.fail(default, f"default arguments of `{node.name}` may only be immutable constants "
                                           "(a mutable default keeps state between calls)")

    def generic_visit(self, node: ast.AST) -> None:
        if not isinstance(node, _ALLOWED_NODES):
            self.fail(node, _WHY_NOT.get(type(node), f"`{type(node).__name__}` is not allowed"))
        super().generic_visit(node)

    def visit_FunctionDef(self, node: ast.FunctionDef) -> None:
        if node.decorator_list:
            self.fail(node, "decorators are not allowed")
        self.generic_visit(node)        # annotations included: they are evaluated when the def runs

    # -- names
    def visit_Name(self, node: ast.Name) -> None:
        name = node.id
        if name.startswith("_"):
            self.fail(node, f"names starting with '_' are not allowed: `{name}`")
        if name in contract.FORBIDDEN_NAMES:
            self.fail(node, f"`{name}` is not available to reward programs")
        if isinstance(node.ctx, ast.Load):
            known = self.defined | {"np", "math"} | set(contract.BUILTIN_NAMES)
            if name not in known:
                self.fail(node, f"unknown name `{name}` (only np, math, the task state and "
                                f"{', '.join(b for b in contract.BUILTIN_NAMES if b[0].islower())} are available)")
        elif name in ("np", "math"):
            self.fail(node, f"`{name}` must not be reassigned")

    def visit_Attribute(self, node: ast.Attribute) -> None:
        self.generic_visit(node)         # innermost first, so the reason names the root of a chain
        attr = node.attr
        if attr.startswith("_"):
            self.fail(node, f"attributes starting with '_' are not allowed: `.{attr}`")
        if isinstance(node.ctx, ast.Store):
            self.fail(node, f"assigning to attributes is not allowed: `.{attr}`")
        base = node.value
        if isinstance(base, ast.Name) and base.id == "np":
            if attr not in contract.NUMPY_NAMES:
                self.fail(node, f"`np.{attr}` is not available; allowed: np.{', np.'.join(contract.NUMPY_NAMES)}")
        elif isinstance(base, ast.Attribute) and isinstance(base.value, ast.Name) and base.value.id == "np":
            if base.attr != "linalg" or attr not in contract.NUMPY_LINALG_NAMES:
                self.fail(node, f"`np.{base.attr}.{attr}` is not available; only np.linalg.norm")
        elif isinstance(base, ast.Name) and base.id == "math":
            if attr not in contract.MATH_NAMES:
                self.fail(node, f"`math.{attr}` is not available; allowed: math.{', math.'.join(contract.MATH_NAMES)}")
        elif attr not in contract.VALUE_ATTRIBUTES:
            self.fail(node, f"attribute `.{attr}` is not allowed; allowed on values: "
                            f"{', '.join(contract.VALUE_ATTRIBUTES)}")

    # -- the task-state interface
    def visit_Call(self, node: ast.Call) -> None:
        f = node.func
        if isinstance(f, ast.Attribute) and f.attr in contract.STATE_METHODS:
            if len(node.args) != 1 or node.keywords:
                self.fail(node, f"state.{f.attr}() takes exactly one name")
                self.generic_visit(node)
                return
            literal = isinstance(node.args[0], ast.Constant) and isinstance(node.args[0].value, str)
            name = node.args[0].value if literal else None   # a computed name is checked when it runs
            if literal and f.attr == "pos" and name not in self.entities:
                self.fail(node, f"state.pos({name!r}): no {name}.x|y|z in the task-state interface; "
                                f"entities with positions: {', '.join(sorted(self.entities))}")
            if literal and f.attr == "flag" and name not in self.state_names:
                self.fail(node, f"state.flag({name!r}): {name!r} is not in the task-state interface")
        self.generic_visit(node)

    def visit_Subscript(self, node: ast.Subscript) -> None:
        key = node.slice
        is_state = isinstance(node.value, ast.Name) and node.value.id in self.state_params
        if isinstance(key, ast.Constant) and isinstance(key.value, str):
            if key.value not in self.state_names:
                self.fail(node, f"unknown task-state name {key.value!r}; documented names: "
                                f"{', '.join(sorted(self.state_names))}")
        if isinstance(node.ctx, ast.Store) and is_state:
            self.fail(node, "the task state is read-only")
        self.generic_visit(node)

    # -- loops
    def _check_iterable(self, it: ast.AST) -> None:
        if isinstance(it, ast.Call) and isinstance(it.func, ast.Name) and it.func.id == "range":
            bounds = [_literal_int(a) for a in it.args]
            if it.keywords or not 1 <= len(bounds) <= 3 or any(b is None for b in bounds):
                self.fail(it, "for-loops may only use range() with integer literal arguments")
                return
            if len(bounds) == 3 and bounds[2] == 0:
                self.fail(it, "range() step must not be zero")
                return
            if len(range(*bounds)) > self.max_loop_bound:
                self.fail(it, f"loop bound {len(range(*bounds))} exceeds {self.max_loop_bound}")
        elif isinstance(it, (ast.Tuple, ast.List)):
            if len(it.elts) > self.max_loop_bound:
                self.fail(it, f"loop over {len(it.elts)} items exceeds {self.max_loop_bound}")
        else:
            self.fail(it, "for-loops may only run over range(<literal>) or a literal tuple/list")

    def visit_For(self, node: ast.For) -> None:
        self.visit(node.iter)
        self._check_iterable(node.iter)
        if node.orelse:
            self.fail(node, "for-else is not allowed")
        self.generic_visit(node)

    def visit_comprehension(self, node: ast.comprehension) -> None:
        if node.is_async:
            self.fail(node.iter, "async comprehensions are not allowed")
        self.visit(node.iter)
        self._check_iterable(node.iter)
        self.generic_visit(node)


def static_check(source: str, state_names: Sequence[str], max_loop_bound: int = 100) -> None:
    """Raise :class:`ProgramRejected` ("parse" or "static") with a reason; return None when the source is fine."""
    try:
        with warnings.catch_warnings():  # e.g. "invalid decimal literal": the program's problem, not the caller's
            warnings.simplefilter("ignore")
            tree = ast.parse(source, "<reward program>")
    except SyntaxError as exc:
        raise ProgramRejected("parse", f"syntax error at line {exc.lineno}: {exc.msg}") from None
    except (ValueError, RecursionError, MemoryError) as exc:   # null bytes, absurd nesting
        raise ProgramRejected("parse", f"cannot parse: {type(exc).__name__}") from None
    checker = _StaticChecker(state_names, max_loop_bound)
    try:
        checker.check_module(tree)
    except RecursionError:
        raise ProgramRejected("static", "the program is nested too deeply") from None
    checker.raise_if_failed()


# ---- the gate ------------------------------------------------------------------------------------------------

def _longest_dip(below: np.ndarray) -> tuple[int, int]:
    """(start, length) of the longest run of True in ``below``; (0, 0) when there is none."""
    best, start, run_start = (0, 0), 0, -1
    for t, b in enumerate(below):
        if b and run_start < 0:
            run_start = t
        if run_start >= 0 and (not b or t == len(below) - 1):
            length = t - run_start + (1 if b else 0)
            if length > best[1]:
                best = (run_start, length)
            run_start = -1
    return best


class RewardProgramGate:
    """Checks reward programs for one task against its interface and its expert demos."""

    def __init__(self, state_names: Sequence[str], num_stages: int, demos: Sequence[Any] = (),
                 cfg: RecognizeConfig | None = None):
        self.state_names = tuple(state_names)
        self.num_stages = int(num_stages)
        self.demos = [as_trace(d) for d in demos]
        self.cfg = loaded_unless_given("recognize", cfg)
        for demo in self.demos:
            missing = set(self.state_names) - set(demo.state_names)
            if missing:
                raise ValueError(f"demo {demo.name} lacks task-state values {sorted(missing)}")

    @classmethod
    def for_task(cls, spec: Any, demos: Sequence[Any] = (), cfg: RecognizeConfig | None = None):
        return cls(spec.state_names, len(spec.stages), demos, cfg)

    def check(self, source: str) -> GateVerdict:
        start = time.monotonic()
        sha = contract.RewardProgram(source).sha256
        try:
            static_check(source, self.state_names, self.cfg.max_loop_bound)
            result = self._run(source)
            summaries = self._check_demos(result.rewards, result.stages)
        except ProgramRejected as rej:
            return GateVerdict(False, rej.check, rej.reason, sha, time.monotonic() - start)
        reason = "passed on %d demo(s)" % len(self.demos) if self.demos else "passed (no demos to check against)"
        return GateVerdict(True, "passed", reason, sha, time.monotonic() - start, summaries, result.rewards,
                           result.stages, result.call_cpu_s)

    def _run(self, source: str) -> SandboxResult:
        if self.demos:
            traces = [(d.state_names, d.state) for d in self.demos]
        else:   # still execute once, on a neutral state, so a program that cannot run is rejected
            traces = [(self.state_names, np.zeros((1, len(self.state_names))))]
        result = run_reward_program(source, traces, cpu_seconds=self.cfg.cpu_seconds,
                                    memory_mb=self.cfg.memory_mb, timeout_s=self.cfg.timeout_s,
                                    budget_ms=(self.cfg.call_budget_median_ms, self.cfg.call_budget_max_ms),
                                    recheck_seed=_RECHECK_SEED)
        if not result.ok:
            raise ProgramRejected("sandbox", result.error)
        self._check_stateless(result)
        return result

    @staticmethod
    def _check_stateless(result: SandboxResult) -> None:
        """The second, shuffled pass must give every step the same answer as the first (equal_nan: a NaN is
        the demos check's to report)."""
        for ti, (r, s, r2, s2) in enumerate(zip(result.rewards, result.stages, result.recheck_rewards,
                                                result.recheck_stages)):
            differ = np.flatnonzero(~((r == r2) | (np.isnan(r) & np.isnan(r2))) | (s != s2))
            if differ.size:
                t = int(differ[0])
                raise ProgramRejected(
                    "sandbox", f"reward() is not a function of the state alone: called again on the same state "
                               f"(trace {ti}, step {t}) in a shuffled order of steps it returned "
                               f"({r2[t]!r}, {int(s2[t])}) instead of ({r[t]!r}, {int(s[t])}), at "
                               f"{differ.size} of {len(r)} steps; keep no state between calls (no lists, dicts or "
                               "counters at top level or in default arguments)")

    def _check_demos(self, rewards: list[np.ndarray], stages: list[np.ndarray]) -> list[dict]:
        n = self.num_stages
        summaries = []
        for r, s in zip(rewards, stages):
            bad = np.flatnonzero(~np.isfinite(r))
            if bad.size:
                raise ProgramRejected("demos", f"the reward is {r[bad[0]]} (not finite) at step {bad[0]}")
            out = np.flatnonzero((s < 0) | (s > n))
            if out.size:
                raise ProgramRejected("demos", f"completed_stages is {s[out[0]]} at step {out[0]}; it must be "
                                               f"between 0 and {n}")
        for i, (demo, r, s) in enumerate(zip(self.demos, rewards, stages)):
            where = f"expert demo {i + 1} ({demo.name})"
            reached = np.maximum.accumulate(s)
            dip_start, dip_len = _longest_dip(s < reached)
            if dip_len > self.cfg.max_stage_dip_steps or (dip_len and s[-1] < reached[-1]):
                t = dip_start
                raise ProgramRejected(
                    "demos", f"on {where} completed_stages drops from {int(reached[t])} to {int(s[t])} at step {t} "
                             f"for {dip_len} step(s) (at most {self.cfg.max_stage_dip_steps} allowed, e.g. while a "
                             "released object falls); stages must switch on in plan order and stay on")
            if demo.success and int(s[-1]) != n:
                raise ProgramRejected(
                    "demos", f"at the end of successful {where} completed_stages is {int(s[-1])}, expected {n} "
                             "(all stages done)")
            rise = float(r[-1] - r[0])
            if rise < self.cfg.min_return_rise:
                raise ProgramRejected(
                    "demos", f"on {where} the reward rises only {rise:.3f} from the first step ({r[0]:.3f}) to "
                             f"the last ({r[-1]:.3f}); it must rise by at least {self.cfg.min_return_rise:g} as "
                             "stages complete")
            summary = {"demo": demo.name, "steps": int(len(r)), "success": demo.success,
                       "reward_first": float(r[0]), "reward_last": float(r[-1]),
                       "reward_min": float(r.min()), "reward_max": float(r.max()),
                       "final_stage": int(s[-1]),
                       "first_step_at_stage": {str(k): int(np.argmax(s >= k)) for k in range(1, n + 1)
                                               if (s >= k).any()}}
            summary["longest_stage_dip_steps"] = dip_len
            if demo.true_stage is not None and len(demo.true_stage) == len(s) and (demo.true_stage >= 0).all():
                # The episode's stage column is "completed so far" (monotone), so compare the running maximum.
                agree = demo.true_stage == reached
                summary["stage_agreement"] = float(np.mean(agree))
                if summary["stage_agreement"] < self.cfg.min_stage_agreement:
                    t = int(np.argmin(agree))
                    raise ProgramRejected(
                        "demos", f"on {where} completed_stages matches the demo's stages on only "
                                 f"{100 * summary['stage_agreement']:.0f}% of steps (at least "
                                 f"{100 * self.cfg.min_stage_agreement:.0f}% needed); first mismatch at step {t}: "
                                 f"program {int(reached[t])}, demo {int(demo.true_stage[t])}. Count the stages in "
                                 "the listed order, each done by its predicate or by a later stage")
            summaries.append(summary)
        return summaries
