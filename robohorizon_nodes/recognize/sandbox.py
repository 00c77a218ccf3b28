"""Run an untrusted reward program over state traces in a resource-limited child process. Nothing else.

The parent (:func:`run_reward_program` for whole traces, :class:`RewardProgramSession` for one step at a time
in a long-lived child) starts ``python -I <this file>`` with an empty environment, an empty
temporary working directory and a wall-clock timeout, and sends one JSON request on stdin: the source, the
state traces (every step of every demo, so one child call evaluates a whole demo set) and the namespaces the
program may see. The child imports numpy, then, before compiling the program, caps itself with
``RLIMIT_CPU``, ``RLIMIT_AS``, ``RLIMIT_FSIZE = 0`` (no file can be written), ``RLIMIT_NOFILE`` (no new file can
be opened), ``RLIMIT_NPROC = 0`` (no fork, for non-root users) and, where the kernel has Linux Landlock, a
ruleset that denies every new file-system access and TCP bind/connect; then it runs the program with
restricted builtins, measuring each call's CPU time (optionally against a budget, a CPU-time alarm stopping a
call at the maximum) and, if asked, calling it again at every step in a shuffled order. It answers one
JSON object on stdout. The gate's AST allow-list is the first line of defence; this is the second.

Run as a script this module imports nothing from the package, so a program cannot reach it.
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import tempfile
import time
from typing import Sequence

import numpy as np

_ERROR_CHARS = 400        # a program cannot make the parent read megabytes of error text


@dataclasses.dataclass
class SandboxResult:
    """What the child said. ``rewards``/``stages``: one array per trace, (T,) float64 / int64."""

    ok: bool
    error: str = ""
    trace_index: int = -1          # where a runtime error happened (-1: before any step)
    step: int = -1
    rewards: list[np.ndarray] = dataclasses.field(default_factory=list)
    stages: list[np.ndarray] = dataclasses.field(default_factory=list)
    seconds: float = 0.0
    filesystem_locked: bool = False   # Landlock denied the child all new file-system access
    over_budget: bool = False         # a call, or the median call, used more CPU time than the budget allows
    call_cpu_s: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0))   # every call, in call order
    # With ``recheck_seed``: the answers of the second, shuffled pass, put back at their steps (as ``rewards``).
    recheck_rewards: list[np.ndarray] = dataclasses.field(default_factory=list)
    recheck_stages: list[np.ndarray] = dataclasses.field(default_factory=list)


def run_reward_program(source: str, traces: Sequence[tuple[Sequence[str], np.ndarray]], *,
                       cpu_seconds: int, memory_mb: int, timeout_s: float,
                       budget_ms: tuple[float, float] | None = None,
                       recheck_seed: int | None = None) -> SandboxResult:
    """Evaluate ``reward(state)`` at every step of every trace in one child process.

    ``traces``: ``(state_names, values)`` pairs, values (T, S) float. ``budget_ms``: (median, max) CPU time
    per call; a program over either fails with ``over_budget`` and the measured figures in ``error``.
    ``recheck_seed``: after the in-order pass, call the program once more at every step in an order shuffled
    by this seed (answers in ``recheck_rewards``/``recheck_stages``): a stateless program answers the same.
    Never raises for a bad program; the reason is in ``SandboxResult.error``.
    """
    request = _request(source, cpu_seconds, memory_mb)
    request["traces"] = [{"names": list(names), "values": np.asarray(values, np.float64).tolist()}
                         for names, values in traces]
    lengths = [len(t["values"]) for t in request["traces"]]
    steps = [(ti, t) for ti, n in enumerate(lengths) for t in range(n)]
    recheck = [steps[i] for i in np.random.default_rng(recheck_seed).permutation(len(steps))] \
        if recheck_seed is not None else []
    request["recheck"] = recheck
    if budget_ms is not None:
        request["budget"] = {"median_ms": float(budget_ms[0]), "max_ms": float(budget_ms[1])}
    start = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="reward_sandbox_") as workdir:
        proc = _start_child(workdir)
        try:
            out, err = proc.communicate(json.dumps(request).encode() + b"\n", timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            return SandboxResult(False, f"timed out after {timeout_s:g} s wall clock",
                                 seconds=time.monotonic() - start)
    seconds = time.monotonic() - start
    if proc.returncode != 0:
        return SandboxResult(False, _death_reason(proc.returncode, err, cpu_seconds), seconds=seconds)
    try:
        reply = json.loads(out.decode())
    except (UnicodeDecodeError, json.JSONDecodeError):
        return SandboxResult(False, "the program's process gave no readable answer", seconds=seconds)
    call_cpu_s = np.asarray(reply.get("call_cpu_ns", []), np.float64) / 1e9
    if not reply.get("ok"):
        return SandboxResult(False, str(reply.get("error", "unknown error"))[:_ERROR_CHARS],
                             trace_index=int(reply.get("trace", -1)), step=int(reply.get("step", -1)),
                             seconds=seconds, filesystem_locked=bool(reply.get("filesystem_locked")),
                             over_budget=bool(reply.get("over_budget")), call_cpu_s=call_cpu_s)
    recheck_rewards = [np.full(n, np.nan) for n in lengths]
    recheck_stages = [np.full(n, -1, np.int64) for n in lengths]
    for (ti, t), value, stage in zip(recheck, reply["recheck_rewards"], reply["recheck_stages"]):
        recheck_rewards[ti][t], recheck_stages[ti][t] = value, stage
    return SandboxResult(True, rewards=[np.asarray(r, np.float64) for r in reply["rewards"]],
                         stages=[np.asarray(s, np.int64) for s in reply["stages"]], seconds=seconds,
                         filesystem_locked=bool(reply.get("filesystem_locked")), call_cpu_s=call_cpu_s,
                         recheck_rewards=recheck_rewards if recheck else [],
                         recheck_stages=recheck_stages if recheck else [])


def _request(source: str, cpu_seconds: int, memory_mb: int) -> dict:
    from robohorizon_nodes.recognize import contract

    return {
        "source": source,
        "function": contract.REWARD_FUNCTION,
        "numpy_names": list(contract.NUMPY_NAMES),
        "linalg_names": list(contract.NUMPY_LINALG_NAMES),
        "math_names": list(contract.MATH_NAMES),
        "builtin_names": [n for n in contract.BUILTIN_NAMES if n not in ("True", "False", "None")],
        "cpu_seconds": int(cpu_seconds),
        "memory_bytes": int(memory_mb) * 1024 * 1024,
    }


def _start_child(workdir: str) -> subprocess.Popen:
    env = {"PATH": os.defpath, "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}
    return subprocess.Popen([sys.executable, "-I", os.path.abspath(__file__)], stdin=subprocess.PIPE,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=workdir, env=env,
                            start_new_session=True)


def _death_reason(returncode: int, err: bytes, cpu_seconds: int) -> str:
    if returncode < 0 and -returncode in (24, 9):   # SIGXCPU, then SIGKILL at the hard limit
        why = f"exceeded the CPU limit of {cpu_seconds} s"
    elif returncode < 0:
        why = f"killed by signal {-returncode}"
    else:
        why = f"exited with status {returncode}"
    tail = err.decode(errors="replace").strip().splitlines()[-1:] or [""]
    return f"the program's process {why} {tail[0][:_ERROR_CHARS]}".strip()


class SandboxError(RuntimeError):
    """A reward program failed in a :class:`RewardProgramSession`."""


class _ChildDied(Exception):
    def __init__(self, reason: str, had_answered: bool):
        super().__init__(reason)
        self.had_answered = had_answered


class RewardProgramSession:
    """One long-lived sandbox child answering one step at a time (for live rewards, e.g. reward_node).

    Same limits as :func:`run_reward_program`; ``cpu_seconds`` is the child's lifetime budget, so when a child
    that had answered earlier steps dies, the step is asked once more of a fresh child (a step that alone
    exhausts a fresh child's budget is an error). ``timeout_s`` bounds each step's answer.

        with RewardProgramSession(source, cpu_seconds=5, memory_mb=512, timeout_s=2) as session:
            reward, stages = session.evaluate(state_names, values)
    """

    def __init__(self, source: str, *, cpu_seconds: int, memory_mb: int, timeout_s: float):
        self.source, self.cpu_seconds, self.memory_mb, self.timeout_s = source, cpu_seconds, memory_mb, timeout_s
        self.restarts = -1
        self._proc: subprocess.Popen | None = None
        self._workdir = tempfile.TemporaryDirectory(prefix="reward_session_")
        self._names: tuple[str, ...] | None = None
        self._answered = 0

    def _ensure_child(self) -> subprocess.Popen:
        if self._proc is None or self._proc.poll() is not None:
            self._proc = _start_child(self._workdir.name)
            request = _request(self.source, self.cpu_seconds, self.memory_mb) | {"session": True}
            self._proc.stdin.write(json.dumps(request).encode() + b"\n")
            self._proc.stdin.flush()
            self._names = None
            self._answered = 0
            self.restarts += 1
        return self._proc

    def evaluate(self, state_names: Sequence[str], values: Sequence[float]) -> tuple[float, int]:
        """``(reward, completed_stages)`` for one step; raises :class:`SandboxError` with the reason."""
        try:
            return self._ask(state_names, values)
        except _ChildDied as died:
            if not died.had_answered:
                raise SandboxError(str(died)) from None
        # The child had answered earlier steps, so it most likely spent its lifetime CPU budget: ask a fresh one.
        try:
            return self._ask(state_names, values)
        except _ChildDied as died:
            raise SandboxError(str(died)) from None

    def _ask(self, state_names: Sequence[str], values: Sequence[float]) -> tuple[float, int]:
        import select

        proc = self._ensure_child()
        had_answered = self._answered > 0
        names = tuple(state_names)
        line = {"values": [float(v) for v in values]}
        if names != self._names:          # names travel only when they change
            line["names"] = list(names)
        try:
            proc.stdin.write(json.dumps(line).encode() + b"\n")
            proc.stdin.flush()
        except BrokenPipeError:
            raise _ChildDied(self._died(proc), had_answered) from None
        self._names = names
        ready, _, _ = select.select([proc.stdout], [], [], self.timeout_s)
        if not ready:
            self.close_child()
            raise SandboxError(f"no answer within {self.timeout_s:g} s wall clock")
        answer = proc.stdout.readline()
        if not answer:
            raise _ChildDied(self._died(proc), had_answered)
        self._answered += 1
        reply = json.loads(answer)
        if not reply.get("ok"):
            raise SandboxError(str(reply.get("error", "unknown error"))[:_ERROR_CHARS])
        return float(reply["reward"]), int(reply["stage"])

    def _died(self, proc: subprocess.Popen) -> str:
        proc.wait(timeout=5)
        err = proc.stderr.read() if proc.stderr else b""
        self._proc = None
        return _death_reason(proc.returncode, err, self.cpu_seconds)

    def close_child(self) -> None:
        if self._proc is not None:
            if self._proc.poll() is None:
                self._proc.kill()
            self._proc.wait(timeout=5)
            for stream in (self._proc.stdin, self._proc.stdout, self._proc.stderr):
                if stream:
                    stream.close()
            self._proc = None

    def close(self) -> None:
        self.close_child()
        self._workdir.cleanup()

    def __enter__(self) -> "RewardProgramSession":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---- the child ---------------------------------------------------------------------------------------------

def _limit_self(cpu_seconds: int, memory_bytes: int) -> None:
    import resource

    resource.setrlimit(resource.RLIMIT_CPU, (cpu_seconds, cpu_seconds + 1))
    resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))
    resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0))
    resource.setrlimit(resource.RLIMIT_NOFILE, (3, 3))       # stdin/stdout/stderr stay; nothing new opens
    resource.setrlimit(resource.RLIMIT_NPROC, (0, 0))
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))


def _lock_filesystem() -> bool:
    """Deny this process every new file-system access (and TCP bind/connect) with Linux Landlock, if the kernel
    has it. Defence in depth for root, where RLIMIT_NPROC does not apply. Returns whether it took effect."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        abi = libc.syscall(444, None, ctypes.c_size_t(0), ctypes.c_uint32(1))   # landlock_create_ruleset VERSION
        if abi < 1:
            return False
        fs_rights = (1 << (13 if abi == 1 else 14 if abi == 2 else 15 if abi < 5 else 16)) - 1

        class RulesetAttr(ctypes.Structure):
            _fields_ = [("handled_access_fs", ctypes.c_uint64), ("handled_access_net", ctypes.c_uint64),
                        ("scoped", ctypes.c_uint64)]

        attr = RulesetAttr(fs_rights, 0b11 if abi >= 4 else 0, 0b11 if abi >= 6 else 0)
        size = 8 if abi < 4 else 16 if abi < 6 else 24
        fd = libc.syscall(444, ctypes.byref(attr), ctypes.c_size_t(size), ctypes.c_uint32(0))
        if fd < 0 or libc.prctl(38, 1, 0, 0, 0) != 0:                           # PR_SET_NO_NEW_PRIVS
            return False
        return libc.syscall(446, fd, ctypes.c_uint32(0)) == 0                    # landlock_restrict_self
    except (OSError, AttributeError):
        return False


def _namespace(request: dict) -> dict:
    import builtins
    import math
    import types

    linalg = types.SimpleNamespace(**{n: getattr(np.linalg, n) for n in request["linalg_names"]})
    numpy_view = types.SimpleNamespace(**{n: (linalg if n == "linalg" else getattr(np, n))
                                          for n in request["numpy_names"]})
    math_view = types.SimpleNamespace(**{n: getattr(math, n) for n in request["math_names"]})
    safe_builtins = {n: getattr(builtins, n) for n in request["builtin_names"]}
    return {"__builtins__": safe_builtins, "np": numpy_view, "math": math_view}


def _state_accessor():
    """One read-only accessor whose data live in closures (no attribute of it leads to them)."""
    current: list = [None, None]        # [row of floats, {name: column}]

    def value(name):
        if not isinstance(name, str) or name not in current[1]:
            raise KeyError(f"unknown task-state name {str(name)[:60]!r}")
        return current[0][current[1][name]]

    class TaskState:
        __slots__ = ()

        def __getitem__(self, name):
            return value(name)

        def pos(self, entity):
            return np.array([value(f"{entity}.x"), value(f"{entity}.y"), value(f"{entity}.z")])

        def flag(self, name):
            return value(name) >= 0.5

    def show(row, columns):
        current[0], current[1] = row, columns

    return TaskState(), show


def _check_output(out) -> tuple[float, int]:
    if not isinstance(out, tuple) or len(out) != 2:
        raise TypeError(f"reward() must return a tuple (reward, completed_stages), got {type(out).__name__}"
                        + (f" of length {len(out)}" if isinstance(out, tuple) else ""))
    value, stages = out
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise TypeError(f"the reward must be a number (float), got {type(value).__name__}")
    if isinstance(stages, (bool, np.bool_)) or not isinstance(stages, (int, np.integer)):
        raise TypeError(f"completed_stages must be an int, got {type(stages).__name__}")
    return float(value), int(stages)


class _OverBudget(Exception):
    """A call of the program spent more CPU time than its budget allows; the message holds the figures."""


class _BudgetedCall:
    """Calls ``fn(state)`` and measures each call's CPU time (time.thread_time_ns: other processes on a loaded
    machine do not count). With a budget, a CPU-time alarm (ITIMER_PROF) stops a call at ``max_ms``, and the
    running median is checked every ``_MEDIAN_EVERY`` calls and at the end."""

    def __init__(self, fn, state, budget: dict | None):
        import signal

        self.fn, self.state, self.budget, self.signal = fn, state, budget, signal
        self.ns: list[int] = []
        if budget:
            signal.signal(signal.SIGPROF, self._alarm)

    @staticmethod
    def _alarm(signum, frame):
        raise _OverBudget("")

    def __call__(self, trace: int, step: int):
        import time

        alarm = self.budget["max_ms"] / 1000.0 if self.budget else 0.0
        stopped = False
        if alarm:
            self.signal.setitimer(self.signal.ITIMER_PROF, alarm)
        start = time.thread_time_ns()
        try:
            out = self.fn(self.state)
        except _OverBudget:
            stopped = True
        finally:
            elapsed = time.thread_time_ns() - start
            if alarm:
                self.signal.setitimer(self.signal.ITIMER_PROF, 0.0)
        self.ns.append(elapsed)
        if self.budget:
            if stopped or elapsed > self.budget["max_ms"] * 1e6:
                spent = f"was stopped after {elapsed / 1e6:.1f} ms" if stopped else f"used {elapsed / 1e6:.1f} ms"
                raise _OverBudget(
                    f"reward() is too slow: one call (trace {trace}, step {step}) {spent} of CPU time; the budget "
                    f"is {self.budget['max_ms']:g} ms per call and a median of {self.budget['median_ms']:g} ms "
                    "(it runs at every control step)")
            if len(self.ns) % _MEDIAN_EVERY == 0:
                self.check_median()
        return out

    def check_median(self) -> None:
        median_ms = float(np.median(self.ns)) / 1e6 if self.ns else 0.0
        if self.budget and median_ms > self.budget["median_ms"]:
            raise _OverBudget(
                f"reward() is too slow: its calls used a median of {median_ms:.3f} ms of CPU time over "
                f"{len(self.ns)} calls (max {max(self.ns) / 1e6:.3f} ms); the budget is a median of "
                f"{self.budget['median_ms']:g} ms per call (it runs at every control step)")


_MEDIAN_EVERY = 32        # calls between checks of the running median: a slow program is stopped early


def _child_main() -> None:
    import builtins, ctypes, math, resource, signal, types  # noqa: E401,F401 -- before Landlock forbids loading them
    request = json.loads(sys.stdin.readline())
    sys.setrecursionlimit(200)
    locked = _lock_filesystem()          # first: creating the ruleset needs a new file descriptor
    _limit_self(request["cpu_seconds"], request["memory_bytes"])
    reply: dict = {"ok": False, "trace": -1, "step": -1, "filesystem_locked": locked}
    call = None
    try:
        scope = _namespace(request)
        exec(compile(request["source"], "<reward program>", "exec"), scope)
        fn = scope.get(request["function"])
        if not callable(fn):
            raise TypeError(f"the program defines no function {request['function']}(state)")
        state, show = _state_accessor()
        if request.get("session"):
            _serve_session(fn, state, show)
            return
        call = _BudgetedCall(fn, state, request.get("budget"))
        traces = request["traces"]
        columns = [{n: i for i, n in enumerate(trace["names"])} for trace in traces]
        in_order = [(ti, t) for ti, trace in enumerate(traces) for t in range(len(trace["values"]))]
        answers = []
        # In order first, then again at the steps listed in "recheck" (a shuffled order): the parent compares.
        for ti, t in in_order + [tuple(x) for x in request.get("recheck", ())]:
            reply["trace"], reply["step"] = ti, t
            show(traces[ti]["values"][t], columns[ti])
            answers.append(_check_output(call(ti, t)))
        call.check_median()
        rewards = [[] for _ in traces]
        stages = [[] for _ in traces]
        for (ti, _), (value, stage) in zip(in_order, answers):
            rewards[ti].append(value)
            stages[ti].append(stage)
        recheck = answers[len(in_order):]
        reply = {"ok": True, "rewards": rewards, "stages": stages, "filesystem_locked": locked,
                 "recheck_rewards": [v for v, _ in recheck], "recheck_stages": [s for _, s in recheck]}
    except _OverBudget as exc:
        reply["error"], reply["over_budget"] = str(exc), True
    except BaseException as exc:        # everything a program does wrong becomes a reason, including MemoryError
        where = f" at trace {reply['trace']}, step {reply['step']}" if reply["step"] >= 0 else ""
        reply["error"] = f"{type(exc).__name__}{where}: {str(exc)[:_ERROR_CHARS]}"
    reply["call_cpu_ns"] = call.ns if call is not None else []
    sys.stdout.write(json.dumps(reply))
    sys.stdout.flush()


def _serve_session(fn, state, show) -> None:
    """One JSON line in ({"values": [...], "names": [...] when they change}), one JSON line out, until EOF."""
    columns: dict = {}
    for line in sys.stdin:
        try:
            step = json.loads(line)
            if "names" in step:
                columns = {n: i for i, n in enumerate(step["names"])}
            show(step["values"], columns)
            value, stage = _check_output(fn(state))
            reply = {"ok": True, "reward": value, "stage": stage}
        except BaseException as exc:  # the session survives a bad step; the caller decides what to do
            reply = {"ok": False, "error": f"{type(exc).__name__}: {str(exc)[:_ERROR_CHARS]}"}
        sys.stdout.write(json.dumps(reply) + "\n")
        sys.stdout.flush()


if __name__ == "__main__":
    _child_main()
