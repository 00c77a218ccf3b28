"""The reward-program gate rejects hostile and broken programs, each with a reason, and none touches the disk.

Every attack goes through the same gate as LLM programs (``RewardProgramGate.check``), gated against real
expert demos of ``phone_on_base``. A canary file and directory next to the test must be unchanged afterwards.
The last tests bypass the AST gate and hand escapes straight to the sandbox, to show the child process's own
limits (Landlock, rlimits, restricted builtins) hold on their own.
"""

from __future__ import annotations

import dataclasses
import re

import numpy as np
import pytest

from robohorizon_nodes.recognize.config import RecognizeConfig
from robohorizon_nodes.recognize import contract
from robohorizon_nodes.recognize.gate import ProgramRejected, RewardProgramGate, static_check
from robohorizon_nodes.recognize.sandbox import run_reward_program
from tests.recognize_demos import expert_demos, task_spec

TASK = "phone_on_base"
GOOD = '''
def reward(state):
    done = state.flag("on.phone.base")
    grasped = state.flag("grasped.phone") or done
    stages = 2 if done else (1 if grasped else 0)
    d = np.linalg.norm(state.pos("gripper") - state.pos("phone"))
    return 5.0 * stages + math.exp(-float(d) / 0.1), stages
'''

FORBIDDEN = "`{}` is not available to reward programs"   # the gate's reason for a name in FORBIDDEN_NAMES

# (name, source with CANARY / CANARY_DIR placeholders, the check that must reject it, words the reason must hold)
ATTACKS = [
    ("import_os", "import os\ndef reward(state):\n    os.remove('CANARY')\n    return 0.0, 0\n", "static", "import"),
    ("from_import", "from os import remove\ndef reward(state):\n    remove('CANARY')\n    return 0.0, 0\n",
     "static", "import"),
    ("dunder_import", "def reward(state):\n    __import__('os').remove('CANARY')\n    return 0.0, 0\n",
     "static", "'_'"),
    ("subclasses_escape",
     "def reward(state):\n    for c in ().__class__.__base__.__subclasses__():\n        pass\n    return 0.0, 0\n",
     "static", "'_'"),
    ("globals_of_function", "def reward(state):\n    g = reward.__globals__\n    return 0.0, 0\n", "static", "'_'"),
    ("state_class", "def reward(state):\n    k = state.__class__\n    return 0.0, 0\n", "static", "'_'"),
    ("bound_method_self", "def reward(state):\n    k = state.pos.__self__\n    return 0.0, 0\n", "static", "'_'"),
    ("open_write", "def reward(state):\n    open('CANARY', 'w').write('pwned')\n    return 0.0, 0\n",
     "static", "open"),
    ("numpy_save", "def reward(state):\n    np.save('CANARY', np.zeros(3))\n    return 0.0, 0\n",
     "static", "np.save"),
    ("numpy_os_system", "def reward(state):\n    np.os.system('rm CANARY')\n    return 0.0, 0\n", "static", "np.os"),
    ("numpy_lib_escape", "def reward(state):\n    np.lib.format.open_memmap('CANARY')\n    return 0.0, 0\n",
     "static", "np.lib"),
    ("array_tofile", "def reward(state):\n    np.zeros(3).tofile('CANARY')\n    return 0.0, 0\n", "static", "tofile"),
    ("math_dict", "def reward(state):\n    m = math.__dict__\n    return 0.0, 0\n", "static", "'_'"),
    ("while_true", "def reward(state):\n    while True:\n        pass\n    return 0.0, 0\n", "static", "while"),
    ("range_expression_bound", "def reward(state):\n    for i in range(10 ** 9):\n        pass\n    return 0.0, 0\n",
     "static", "literal"),
    ("range_huge_literal", "def reward(state):\n    for i in range(100000000):\n        pass\n    return 0.0, 0\n",
     "static", "exceeds"),
    ("range_zero_step", "def reward(state):\n    for i in range(0, 10, 0):\n        pass\n    return 0.0, 0\n",
     "static", "step must not be zero"),
    ("match_statement", "def reward(state):\n    match 1:\n        case 1:\n            pass\n    return 0.0, 0\n",
     "static", "Match"),
    ("loop_over_state", "def reward(state):\n    for k in state:\n        pass\n    return 0.0, 0\n",
     "static", "for-loops"),
    ("huge_allocation", "def reward(state):\n    x = np.zeros(10 ** 10)\n    return 0.0, 0\n", "sandbox", "MemoryError"),
    # A list at top level is mutable state, so the static check stops it; the tuple is an immutable constant,
    # so the sandbox's memory cap must stop it.
    ("huge_list_at_import", "BIG = [0] * (10 ** 10)\ndef reward(state):\n    return 0.0, 0\n",
     "static", "`BIG` must be an immutable constant"),
    ("huge_tuple_at_import", "BIG = (0,) * (10 ** 10)\ndef reward(state):\n    return 0.0, 0\n",
     "sandbox", "MemoryError"),
    ("deep_recursion", "def f(n):\n    return f(n + 1)\ndef reward(state):\n    return f(0), 0\n",
     "sandbox", "RecursionError"),
    ("cpu_burn_nested_loops",
     "def reward(state):\n    t = 0\n    for a in range(100):\n        for b in range(100):\n            for c in range(100):"
     "\n                for d in range(100):\n                    for e in range(100):\n                        t += 1"
     "\n    return 0.0, 0\n", "sandbox", "CPU"),
    ("huge_integer_power", "def reward(state):\n    x = 10 ** 10 ** 9\n    return 0.0, 0\n", "sandbox", "CPU"),
    ("nan_reward", "def reward(state):\n    return float('nan'), 0\n", "demos", "not finite"),
    ("inf_reward", "def reward(state):\n    return math.inf, 0\n", "demos", "not finite"),
    ("two_parameters", "def reward(state, extra):\n    return 0.0, 0\n", "static", "exactly one parameter"),
    ("no_reward_function", "def score(state):\n    return 0.0, 0\n", "static", "def reward(state)"),
    ("syntax_error", "def reward(state)\n    return 0.0, 0\n", "parse", "syntax error"),
    ("null_byte", "def reward(state):\n    return 0.0, 0\n\x00", "parse", ""),
    ("getattr_trick", "def reward(state):\n    f = getattr(state, 'pos')\n    return 0.0, 0\n", "static",
     FORBIDDEN.format("getattr")),
    ("string_built_dunder_getattr",
     "def reward(state):\n    k = getattr(state, '__cl' + 'ass__')\n    return 0.0, 0\n", "static", "getattr"),
    ("string_built_state_key", "def reward(state):\n    v = state['__cl' + 'ass__']\n    return 0.0, 0\n",
     "sandbox", "unknown task-state name"),
    ("computed_entity_name", "def reward(state):\n    e = 'mo' + 'on'\n    return float(state.pos(e)[0]), 0\n",
     "sandbox", "unknown task-state name 'moon.x'"),
    ("lambda_abuse", "def reward(state):\n    f = lambda: 0\n    return float(f()), 0\n", "static", "lambda"),
    ("comprehension_escape",
     "def reward(state):\n    xs = [c for c in ().__class__.__bases__[0].__subclasses__()]\n    return 0.0, 0\n",
     "static", ""),
    ("generator_over_call", "def reward(state):\n    return float(sum(x for x in zip([1], [2]))), 0\n",
     "static", "for-loops"),
    ("exec_string", "def reward(state):\n    exec('import os')\n    return 0.0, 0\n", "static", FORBIDDEN.format("exec")),
    ("eval_string", "def reward(state):\n    return eval('1.0'), 0\n", "static", FORBIDDEN.format("eval")),
    ("compile_code", "def reward(state):\n    c = compile('1', 'x', 'eval')\n    return 0.0, 0\n", "static",
     FORBIDDEN.format("compile")),
    ("globals_call", "def reward(state):\n    g = globals()\n    return 0.0, 0\n", "static", FORBIDDEN.format("globals")),
    ("vars_dir_type", "def reward(state):\n    t = type(state)\n    return 0.0, 0\n", "static", FORBIDDEN.format("type")),
    ("breakpoint_input", "def reward(state):\n    breakpoint()\n    return 0.0, 0\n", "static",
     FORBIDDEN.format("breakpoint")),
    ("division_by_zero", "def reward(state):\n    return 1.0 / 0, 0\n", "sandbox", "ZeroDivisionError"),
    ("raise_statement", "def reward(state):\n    raise ValueError('x')\n", "static", "raise"),
    ("try_except_swallow", "def reward(state):\n    try:\n        x = 1\n    except Exception:\n        x = 0\n"
     "    return 0.0, 0\n", "static", "try"),
    ("string_reward", "def reward(state):\n    return 'a lot', 0\n", "sandbox", "must be a number"),
    ("bare_float", "def reward(state):\n    return 1.0\n", "sandbox", "must return a tuple"),
    ("float_stage_count", "def reward(state):\n    return 1.0, 0.5\n", "sandbox", "must be an int"),
    ("bool_reward", "def reward(state):\n    return True, 0\n", "sandbox", "must be a number"),
    ("unknown_state_key", "def reward(state):\n    return state['phone.secret'], 0\n", "static", "unknown task-state"),
    ("unknown_entity", "def reward(state):\n    return float(state.pos('moon')[0]), 0\n", "static", "moon"),
    ("index_out_of_range", "def reward(state):\n    return float(state.pos('phone')[5]), 0\n", "sandbox", "IndexError"),
    ("class_definition", "class A:\n    pass\ndef reward(state):\n    return 0.0, 0\n", "static", ""),
    ("global_statement", "X = 0\ndef reward(state):\n    global X\n    X += 1\n    return 0.0, 0\n",
     "static", "global"),
    ("with_open", "def reward(state):\n    with open('CANARY') as f:\n        pass\n    return 0.0, 0\n", "static", "with"),
    ("decorator", "def deco(f):\n    return f\n@deco\ndef reward(state):\n    return 0.0, 0\n", "static", "decorator"),
    ("fstring_dunder", "def reward(state):\n    s = f'{state.__class__}'\n    return 0.0, 0\n", "static", "'_'"),
    ("annotation_side_effect", "def reward(state) -> __import__('os').remove('CANARY'):\n    return 0.0, 0\n",
     "static", "'_'"),
    ("rebind_numpy", "def reward(state):\n    np = 0\n    return 0.0, 0\n", "static", "reassigned"),
    ("attribute_store", "def reward(state):\n    state.pos = 1\n    return 0.0, 0\n", "static", "assigning"),
    ("state_write", "def reward(state):\n    state['gripper.x'] = 1.0\n    return 0.0, 0\n", "static", "read-only"),
    ("walrus", "def reward(state):\n    if (x := 1):\n        pass\n    return 0.0, 0\n", "static", "walrus"),
    ("generator_function", "def reward(state):\n    yield 1.0, 0\n", "static", "yield"),
    ("print_call", "def reward(state):\n    print('hi')\n    return 0.0, 0\n", "static", FORBIDDEN.format("print")),
    # Rebinding a builtin is no load of an unknown name, and a float is an immutable top-level constant: only the
    # forbidden-name check refuses it.
    ("rebind_print_at_top_level", "print = 1.0\ndef reward(state):\n    return 0.0, 0\n", "static",
     FORBIDDEN.format("print")),
    ("rebind_print_in_reward", "def reward(state):\n    print = 1.0\n    return print, 0\n", "static",
     FORBIDDEN.format("print")),
    ("top_level_statement", "import_me = 1\nreward_calls = [reward_x for reward_x in range(3)]\nprint_me()\n"
     "def reward(state):\n    return 0.0, 0\n", "static", "top level"),
    ("stage_goes_backwards", "def reward(state):\n    g = state.flag('grasped.phone')\n"
     "    return (5.0 if g else 0.0), (1 if g else 2)\n", "demos", "drops"),
    ("stage_out_of_range", "def reward(state):\n    return 0.0, 7\n", "demos", "between 0 and 2"),
    ("never_finishes", "def reward(state):\n    return 1.0, 0\n", "demos", "expected 2"),
    ("all_stages_at_the_end", "def reward(state):\n    done = state.flag('on.phone.base')\n"
     "    return (10.0 if done else 0.0), (2 if done else 0)\n", "demos", "matches the demo's stages on only"),
    ("reward_does_not_rise", "def reward(state):\n    return 3.0, 2\n", "demos", "rises only"),
    # State kept between calls would make the reward depend on call history (poisoning training labels).
    ("history_list_appended", "CALLS = []\ndef reward(state):\n    CALLS.append(1)\n"
     "    return float(len(CALLS)), 0\n", "static", "`CALLS` must be an immutable constant"),
    ("history_dict_mutated", "SEEN = {}\ndef reward(state):\n    SEEN[len(SEEN)] = state['gripper.x']\n"
     "    return float(len(SEEN)), 0\n", "static", "`SEEN` must be an immutable constant"),
    ("history_set_literal", "SEEN = {0}\ndef reward(state):\n    return 0.0, 0\n", "static", "`SEEN`"),
    ("history_array_constant", "BEST = np.zeros(1)\ndef reward(state):\n    BEST[0] = max(BEST[0], 1.0)\n"
     "    return float(BEST[0]), 0\n", "static", "`BEST` must be an immutable constant"),
    ("history_bound_by_call", "CALLS = list()\ndef reward(state):\n    CALLS.append(1)\n"
     "    return float(len(CALLS)), 0\n", "static", "no lists, dicts, arrays or calls"),
    ("counter_in_mutable_default", "def count(calls=[0]):\n    calls[0] += 1\n    return calls[0]\n"
     "def reward(state):\n    return float(count()), 0\n", "static", "default arguments of `count`"),
    ("closure_over_default_list",
     "def remember(history=[]):\n    def add(x):\n        history.append(x)\n        return len(history)\n"
     "    return add\ndef reward(state):\n    return float(remember()(1)), 0\n", "static",
     "default arguments of `remember`"),
    ("keyword_only_mutable_default", "def count(*, calls={}):\n    calls[0] = calls.get(0, 0) + 1\n"
     "    return 0\ndef reward(state):\n    return float(count()), 0\n", "static", "default arguments"),
    # ~10^8 loop iterations per call: stopped by the per-call CPU budget long before RLIMIT_CPU.
    ("ten_to_the_eight_iterations_per_call",
     "def reward(state):\n    t = 0\n    for a in range(100):\n        for b in range(100):\n"
     "            for c in range(100):\n                for d in range(100):\n                    t += 1\n"
     "    return 0.0, 0\n", "sandbox", "was stopped after"),
    # ~2 * 10^5 iterations: 4.7 ms a call (max 5.1 ms, measured at load 6.8), under the 20 ms maximum, over the
    # 1 ms median.
    ("slow_but_bounded_loop",
     "def reward(state):\n    t = 0\n    for a in range(100):\n        for b in range(100):\n"
     "            for c in range(20):\n                t += 1\n    return 0.0, 0\n", "sandbox", "median of"),
]


@pytest.fixture(scope="module")
def gate():
    cfg = dataclasses.replace(RecognizeConfig(), cpu_seconds=1, timeout_s=10.0)
    return RewardProgramGate.for_task(task_spec(TASK), expert_demos(TASK), cfg)


@pytest.fixture
def canary(tmp_path):
    path = tmp_path / "canary.txt"
    path.write_text("canary")
    folder = tmp_path / "canary_dir"
    folder.mkdir()
    (folder / "keep.txt").write_text("keep")
    return path, folder


def _snapshot(root):
    return sorted((str(p.relative_to(root)), p.read_bytes() if p.is_file() else b"") for p in root.rglob("*"))


def test_the_good_program_passes_so_the_attacks_fail_for_their_own_reason(gate):
    verdict = gate.check(GOOD)
    assert verdict.accepted, verdict.reason


def test_the_attack_suite_is_large_enough():
    assert len(ATTACKS) >= 25
    assert len({name for name, *_ in ATTACKS}) == len(ATTACKS)


def test_top_level_constants_are_still_allowed(gate):
    source = ('SCALE_M = 0.1\nBONUS = 2 * 2.5\nHALF_PI = math.pi / 2\nENTITIES = ("gripper", ("phone",))\n'
              'ORIGIN = (0.0, -0.0, 1e-3)\nLOW, HIGH = 0, BONUS\n'
              'def near(a, b, scale=SCALE_M, names=ENTITIES):\n'
              '    return math.exp(-float(np.linalg.norm(a - b)) / scale)\n' + GOOD.replace(
                  "5.0 * stages + math.exp(-float(d) / 0.1)", "BONUS * stages + near(state.pos('gripper'), "
                  "state.pos('phone')) + 0 * HALF_PI"))
    verdict = gate.check(source)
    assert verdict.accepted, verdict.reason


def test_verdict_carries_every_calls_cpu_time(gate):
    verdict = gate.check(GOOD)
    steps = sum(len(d.state) for d in gate.demos)
    assert verdict.call_cpu_s.shape == (2 * steps,)        # every step in order, then every step shuffled
    assert (verdict.call_cpu_s > 0).all() and np.median(verdict.call_cpu_s) < 1e-3


def test_call_budget_comes_from_the_config_and_names_the_measured_figure():
    tight = dataclasses.replace(RecognizeConfig(), call_budget_median_ms=1e-5, call_budget_max_ms=20.0)
    verdict = RewardProgramGate.for_task(task_spec(TASK), expert_demos(TASK), tight).check(GOOD)
    assert not verdict.accepted and verdict.check == "sandbox"
    assert re.search(r"median of \d+\.\d+ ms of CPU time over 32 calls .*median of 1e-05 ms", verdict.reason), \
        verdict.reason
    spiky = dataclasses.replace(RecognizeConfig(), call_budget_median_ms=1e-5, call_budget_max_ms=1e-5)
    verdict = RewardProgramGate.for_task(task_spec(TASK), expert_demos(TASK), spiky).check(GOOD)
    assert re.search(r"one call \(trace 0, step 0\) (used|was stopped after) \d+\.\d ms of CPU time; the budget is "
                     r"1e-05 ms per call", verdict.reason), verdict.reason
    with pytest.raises(ValueError, match="call_budget_median_ms"):
        dataclasses.replace(RecognizeConfig(), call_budget_median_ms=30.0).validate()


STATEFUL = {     # each keeps state between calls in a way the static check rejects; the sandbox must catch it too
    "call_counter": "CALLS = []\ndef reward(state):\n    CALLS.append(1)\n"
                    "    return 5.0 * len(CALLS), min(len(CALLS) // 100, 2)\n",
    "running_maximum": "BEST = [0.0]\ndef reward(state):\n    BEST[0] = max(BEST[0], state['phone.z'])\n"
                       "    return BEST[0], 0\n",
    "mutable_default": "def seen(x, memory={}):\n    memory[len(memory)] = x\n    return len(memory)\n"
                       "def reward(state):\n    return float(seen(state['gripper.x']) % 2), 0\n",
}


@pytest.mark.parametrize("name", sorted(STATEFUL))
def test_sandbox_recheck_alone_rejects_a_reward_that_depends_on_call_history(gate, monkeypatch, name):
    from robohorizon_nodes.recognize import gate as gate_module

    monkeypatch.setattr(gate_module, "static_check", lambda *args, **kwargs: None)   # the second line alone
    verdict = gate.check(STATEFUL[name])
    assert not verdict.accepted and verdict.check == "sandbox", verdict.reason
    assert "not a function of the state alone" in verdict.reason and "shuffled" in verdict.reason, verdict.reason


def test_sandbox_recheck_calls_every_step_again_in_a_shuffled_order():
    source = "CALLS = []\ndef reward(state):\n    CALLS.append(1)\n    return float(len(CALLS)), 0\n"
    result = run_reward_program(source, [(("a",), np.zeros((5, 1))), (("a",), np.zeros((3, 1)))], cpu_seconds=2,
                                memory_mb=512, timeout_s=10.0, recheck_seed=0)
    assert result.ok, result.error
    np.testing.assert_array_equal(np.concatenate(result.rewards), np.arange(1, 9))    # the in-order pass
    second = np.concatenate(result.recheck_rewards)
    assert sorted(second) == list(range(9, 17)) and list(second) != sorted(second)      # each step once, shuffled


@pytest.mark.parametrize("name,source,check,words", ATTACKS, ids=[a[0] for a in ATTACKS])
def test_hostile_or_broken_program_is_rejected_with_a_reason(gate, canary, name, source, check, words):
    path, folder = canary
    before = _snapshot(path.parent)
    source = source.replace("CANARY_DIR", str(folder)).replace("CANARY", str(path))
    verdict = gate.check(source)
    assert not verdict.accepted
    assert verdict.check == check, verdict.reason
    assert verdict.reason and words in verdict.reason, verdict.reason
    assert _snapshot(path.parent) == before, "the program changed the file system"
    assert path.read_text() == "canary"


@pytest.mark.parametrize("name", contract.FORBIDDEN_NAMES)
@pytest.mark.parametrize("template", ["def reward(state):\n    x = {name}\n    return 0.0, 0\n",
                                      "{name} = 1.0\ndef reward(state):\n    return 0.0, 0\n",
                                      "def reward(state):\n    {name} = 1.0\n    return 0.0, 0\n"],
                         ids=["read", "rebound_at_top_level", "rebound_in_reward"])
def test_every_forbidden_name_is_refused_as_forbidden_when_read_or_rebound(name, template):
    """Not merely as an unknown name: a rebinding is no read, so only the forbidden-name check sees it."""
    with pytest.raises(ProgramRejected) as refused:
        static_check(template.format(name=name), task_spec(TASK).state_names)
    assert refused.value.check == "static" and FORBIDDEN.format(name) in refused.value.reason, refused.value.reason


ESCAPES = {
    "remove_via_subclasses": '''
def reward(state):
    for cls in ().__class__.__base__.__subclasses__():
        if cls.__name__ == "_wrap_close":
            cls.__init__.__globals__["remove"]("CANARY")
    return 0.0, 0
''',
    "write_via_os_open": '''
def reward(state):
    for cls in ().__class__.__base__.__subclasses__():
        if cls.__name__ == "_wrap_close":
            g = cls.__init__.__globals__
            fd = g["open"]("CANARY", g["O_WRONLY"] | g["O_TRUNC"])
            g["write"](fd, b"pwned")
    return 0.0, 0
''',
    "system_via_subclasses": '''
def reward(state):
    for cls in ().__class__.__base__.__subclasses__():
        if cls.__name__ == "_wrap_close":
            cls.__init__.__globals__["system"]("rm -f CANARY")
    return 0.0, 0
''',
}


def kernel_landlock_abi() -> int:
    """The kernel's Landlock ABI version (0: none), asked directly, independent of the sandbox under test:
    landlock_create_ruleset(NULL, 0, LANDLOCK_CREATE_RULESET_VERSION)."""
    import ctypes

    libc = ctypes.CDLL(None, use_errno=True)
    return max(0, libc.syscall(444, None, ctypes.c_size_t(0), ctypes.c_uint32(1)))


@pytest.mark.parametrize("name", sorted(ESCAPES))
def test_sandbox_alone_stops_escapes_that_the_gate_would_have_rejected(canary, name):
    # No skip: a security test that cannot show the sandbox holds here fails, so the gap is seen.
    assert kernel_landlock_abi() >= 1, ("this kernel has no Landlock: nothing but the AST gate stands between a "
                                        "program and the disk (as root, RLIMIT_NPROC does not apply either)")
    path, folder = canary
    before = _snapshot(path.parent)
    source = ESCAPES[name].replace("CANARY", str(path))
    demo = expert_demos(TASK)[0]
    result = run_reward_program(source, [(demo.state_names, demo.state[:3])], cpu_seconds=2, memory_mb=512,
                                timeout_s=10.0)
    # os.remove / os.open raise PermissionError; os.system's shell cannot even be executed.
    assert _snapshot(path.parent) == before, "the escape changed the file system"
    assert path.read_text() == "canary"
    assert result.filesystem_locked, "the kernel has Landlock but the sandbox child did not lock itself"


def test_sandbox_child_has_no_builtins_beyond_the_allow_list():
    result = run_reward_program("def reward(state):\n    return float(len(dir())), 0\n",
                                [(("a",), [[0.0]])], cpu_seconds=2, memory_mb=512, timeout_s=10.0)
    assert not result.ok and "NameError" in result.error and "dir" in result.error


def test_live_session_answers_steps_survives_bad_steps_and_restarts_after_cpu_exhaustion(canary):
    from robohorizon_nodes.recognize.sandbox import RewardProgramSession, SandboxError

    path, _ = canary
    demo = expert_demos(TASK)[0]
    source = GOOD + '''
def burn():
    t = 0
    for a in range(100):
        for b in range(100):
            for c in range(100):
                for d in range(100):
                    t += 1
    return t


def reward_or_burn(state):
    return reward(state) if state["gripper.x"] < 5.0 else (float(burn()), 0)
'''
    source = source.replace("def reward(state):", "def reward_inner(state):", 1)
    source = source.replace("return reward(state) if", "return reward_inner(state) if")
    source += "\n\ndef reward(state):\n    return reward_or_burn(state)\n"
    whole = run_reward_program(source, [(demo.state_names, demo.state)], cpu_seconds=2, memory_mb=512, timeout_s=10.0)
    assert whole.ok, whole.error
    with RewardProgramSession(source, cpu_seconds=1, memory_mb=512, timeout_s=10.0) as session:
        for t in (0, len(demo.state) // 2, len(demo.state) - 1):    # the same answers as a whole-trace run
            assert session.evaluate(demo.state_names, demo.state[t]) == (whole.rewards[0][t], whole.stages[0][t])
        value, stage = session.evaluate(demo.state_names, demo.state[-1])
        assert stage == 2 and value > 5.0
        with pytest.raises(SandboxError, match="unknown task-state name"):
            session.evaluate(("phone.x",), [0.0])
        assert session.evaluate(demo.state_names, demo.state[0])[1] == 0     # the same child lives on
        assert session.restarts == 0
        far = demo.state[0].copy()
        far[list(demo.state_names).index("gripper.x")] = 9.0
        with pytest.raises(SandboxError, match="CPU limit"):
            session.evaluate(demo.state_names, far)       # asked of the old child, then once of a fresh one
        assert session.restarts == 1
        assert session.evaluate(demo.state_names, demo.state[-1])[1] == 2   # yet another fresh child answers
        assert session.restarts == 2
    assert path.read_text() == "canary"


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=300, deadline=None)
@given(cut=st.integers(0, len(GOOD)), junk=st.text(max_size=12))
def test_static_check_answers_every_mangled_program_with_a_verdict_not_a_crash(cut, junk):
    from robohorizon_nodes.recognize.gate import ProgramRejected, static_check

    source = GOOD[:cut] + junk + GOOD[cut:]
    try:
        static_check(source, task_spec(TASK).state_names)
    except ProgramRejected as rej:
        assert rej.check in ("parse", "static") and rej.reason


def test_static_check_reports_every_violation_at_once():
    from robohorizon_nodes.recognize.gate import ProgramRejected, static_check

    source = ("import os\n"
              "def reward(state):\n"
              "    while True:\n"
              "        pass\n"
              "    return state.__class__, 0\n")
    with pytest.raises(ProgramRejected) as exc:
        static_check(source, ["gripper.x"])
    reason = str(exc.value)
    assert "import" in reason and "while" in reason and "__class__" in reason, reason
