"""Compute, and with ``--write`` store, the behaviour pins that tests/test_behaviour_pins.py compares against.

    python tests/golden/make_behaviour_pins.py            # compute and print how they compare to the stored pins
    python tests/golden/make_behaviour_pins.py --write    # overwrite tests/golden/behaviour_pins.json

Regenerate ONLY when a behaviour change is intended (a new expert waypoint, a new gate check, a new KMV-MAE
init...), and say so in the commit message: which pins changed and why. A refactor must leave every pin as it is.

Pins are values, compared with the tolerances of ``TOLERANCES`` (never hashes of float bytes: those differ between
CPU models of one machine kind, through libm's FMA code paths, numpy's SIMD loops and torch's kernels).
``tests/golden/pin_spread.py`` measures how far each pin moves when those kernels change on one machine; the
tolerances below are chosen from its figures.

What is pinned:
  expert          every registered task, seeds 0 and 1, headless scripted-expert rollout: step count, success,
                  final stage, the first step of every stage, the task-state names, and at the steps of
                  ``CHECKPOINTS`` up to the task's ``PIN_HORIZON`` (where physics does not diverge) the action,
                  task state, joint positions and gripper state
  expert_episode  one full ``rollout_expert`` Episode (phone_on_base, seed 0, 16 px images): every array's
                  dtype and shape, and its values at ``EPISODE_CHECKPOINTS`` (images as per-view, per-channel means)
  gate_attacks    the attack programs of tests/test_recognize_gate_attacks.py (and its GOOD program) through
                  that test's gate: accepted, failed check, the reason's first words; for an accepted program its
                  per-demo return, rewards at the checkpoints and first step of every stage
  compiled        the offline plan compiler's program for every task (its source text, exact) gated against the
                  headless expert traces above (seeds 0, 1): verdict, reason's first words, the same reward pins
  kmv_mae         KMVMAEPretrainer on the ``cpu`` preset with synthetic seeded episodes, 1 torch thread: every
                  initial parameter's shape, mean and std, and the first 3 train steps' losses, grad norms and
                  learning rates
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

GOLDEN_PATH = Path(__file__).with_name("behaviour_pins.json")
EXPERT_SEEDS = (0, 1)
EPISODE_PIN = ("phone_on_base", 0, 16)          # task, seed, image resolution (px)
CANARY = "/nonexistent/robohorizon-pin-canary"  # a fixed path so reasons never hold a tmp dir's name
REASON_WORDS = 6                                # leading words of a gate reason that are pinned
KMV_MAE_STEPS = 3
# Steps whose values are pinned (those a trace has). The scripted experts of the contact-rich tasks diverge
# chaotically once they touch things: with libm's non-FMA paths (tests/golden/pin_spread.py) the largest move over
# all 26 expert traces was 1e-9 up to step 10, 1.1e-4 at 20, 2.0e-3 at 40, 7.9e-3 at 80 and 2.6e-2 at 160, while
# step counts, stage steps and success did not change at all. So each task's values are pinned up to the last
# checkpoint where no variant moved them by more than 1e-6 (``PIN_HORIZON``), and the rest of a trace by its step
# counts and stages (empty_container moved 5.8e-8 at 160, too close to the tolerance: it stops at 80). Without
# the late checkpoints a 5 mm higher hover in phone_on_base's expert went unnoticed by
# the expert pin; with them it fails.
CHECKPOINTS = (0, 5, 10, 20, 40, 80, 160)
PIN_HORIZON = {"empty_container": 80, "phone_on_base": 160, "put_rubbish_in_bin": 160,
               "take_umbrella_out_of_stand": 160, "stack_wine": 10}
DEFAULT_PIN_HORIZON = 20
EPISODE_CHECKPOINTS = CHECKPOINTS   # phone_on_base: within 1e-8 to its end
ROUND = 9                                       # decimals stored: far below every tolerance


@dataclasses.dataclass(frozen=True)
class Tolerance:
    """How far a pinned leaf may move. Floats: |actual - expected| <= atol + rtol * |expected|. Integers under a
    key of ``margin_keys``: within ``margin`` steps. Everything else (bools, strings, other ints): exact."""

    atol: float = 0.0
    rtol: float = 0.0
    margin: int = 0
    margin_keys: tuple[str, ...] = ()
    atol_under: tuple[tuple[str, float], ...] = ()   # (field, atol) for floats below a field of that name

    def atol_at(self, where: str) -> float:
        return next((atol for name, atol in self.atol_under if f"/{name}/" in f"{where}/"), self.atol)


# Chosen from tests/golden/pin_spread.py on an AMD EPYC (AVX2) machine of this kind (libm without FMA, numpy
# without AVX2, OpenBLAS's Sandy Bridge kernels, ATen's scalar kernels), with ~100x headroom over the largest move
# of each section where one was measured: expert values within their horizon 1e-9; the episode's arrays 7e-9;
# rewards within the horizon 0, returns 2.8e-5 relative (stack_wine, where contact shifts the shaping); KMV-MAE losses and grad
# norms 8e-7 relative (the Intel machine the first pins came from differed by 3.5e-7 in a grad norm). Step counts
# and stage steps moved by 0; a margin of 2 steps still tells a changed expert apart. Images (per-view channel
# means of 0-255 levels over 256 pixels) did not move; 0.5 lets a couple of pixels of a 16 px view differ.
TOLERANCES = {
    "expert": Tolerance(atol=1e-6, margin=2, margin_keys=("steps", "stage_steps")),
    "expert_episode": Tolerance(atol=1e-6, rtol=1e-6, margin=2, margin_keys=("steps", "stage_steps"),
                                atol_under=(("images", 0.5),)),
    "gate_attacks": Tolerance(atol=1e-6, rtol=1e-3, margin=2, margin_keys=("steps", "stage_steps")),
    "compiled": Tolerance(atol=1e-6, rtol=1e-3, margin=2, margin_keys=("steps", "stage_steps")),
    "kmv_mae": Tolerance(atol=1e-6, rtol=1e-4),
}


def _num(x) -> float:
    x = float(x)
    return x if not math.isfinite(x) else round(x, ROUND)


def values_at(arr, steps=CHECKPOINTS) -> dict[str, list[float]]:
    """``{str(t): values}`` of a time-major array at each checkpoint it has. A step holding more than 64 numbers
    (a four-view image) is reduced to the mean over everything but its first and last axes (view, channel)."""
    arr = np.asarray(arr, np.float64)
    out = {}
    for t in steps:
        if t >= len(arr):
            continue
        v = arr[t]
        if v.size > 64 and v.ndim >= 2:
            v = v.reshape(v.shape[0], -1, v.shape[-1]).mean(axis=1)
        out[str(t)] = [_num(x) for x in np.ravel(v)]
    return out


def stage_steps(stage) -> list[int]:
    """The first step at which each stage above the initial one is reached."""
    stage = np.asarray(stage, np.int64)
    return [int(np.argmax(stage >= s)) for s in range(int(stage[0]) + 1, int(stage.max()) + 1)]


def reason_start(reason: str) -> str:
    return " ".join(reason.split()[:REASON_WORDS])


# ---- scripted expert ------------------------------------------------------------------------------------------
def expert_traces() -> dict[str, dict]:
    """``"task/seedN"`` -> per-step arrays of the headless expert rollout (same loop as ``rollout_expert``)."""
    from robohorizon_nodes.sim.scene import Scene
    from robohorizon_nodes.sim.tasks import TASKS, make_task

    traces = {}
    with Scene() as scene:
        for name in TASKS:
            for seed in EXPERT_SEEDS:
                task = make_task(name)
                names = task.spec.state_names
                o = scene.reset(task, seed, render=False)
                actions, obs = [], [o]
                for action in task.expert(scene):
                    if scene.step_id >= scene.max_steps:
                        break
                    actions.append(np.asarray(action, np.float64))
                    o = scene.step(action, render=False)
                    obs.append(o)
                traces[f"{name}/seed{seed}"] = {
                    "state_names": tuple(names),
                    "action": np.array(actions, np.float64).reshape(-1, 4),
                    "task_state": np.array([[x.task_state[n] for n in names] for x in obs], np.float64),
                    "joint_pos": np.array([x.joint_pos for x in obs], np.float64),
                    "gripper_open": np.array([float(x.gripper_open) for x in obs], np.float64),
                    "stage": np.array([x.stage for x in obs], np.int64),
                    "success": np.array([bool(x.success) for x in obs], np.bool_),
                }
    return traces


def pinned_checkpoints(task: str) -> tuple[int, ...]:
    horizon = PIN_HORIZON.get(task, DEFAULT_PIN_HORIZON)
    return tuple(t for t in CHECKPOINTS if t <= horizon)


def expert_pins(traces: dict[str, dict]) -> dict[str, dict]:
    pins = {}
    for key, tr in traces.items():
        steps = pinned_checkpoints(key.split("/")[0])
        pins[key] = {"steps": int(len(tr["action"])), "success": bool(tr["success"][-1]),
                     "final_stage": int(tr["stage"][-1]), "stage_steps": stage_steps(tr["stage"]),
                     "state_names": list(tr["state_names"]),
                     **{k: values_at(tr[k], steps) for k in ("action", "task_state", "joint_pos", "gripper_open")}}
    return pins


def expert_episode_pins() -> dict[str, dict]:
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.sim.env import rollout_expert
    from robohorizon_nodes.sim.scene import Scene

    task, seed, px = EPISODE_PIN
    with Scene(load_section("sim", preset="cpu", overrides={"resolution": px})) as scene:
        episode = rollout_expert(scene, task, seed)
    arrays = episode.arrays()
    pin = {k: {"dtype": np.asarray(v).dtype.str, "shape": list(np.shape(v)), "at": values_at(v, EPISODE_CHECKPOINTS)}
           for k, v in arrays.items()}
    pin["steps"] = int(len(arrays["action"]))
    if "stage" in arrays:
        pin["stage_steps"] = stage_steps(arrays["stage"])
    pin["state_names"] = list(episode.state_names)
    pin["description"] = episode.description
    return {f"{task}/seed{seed}/{px}px": pin}


# ---- reward-program gate --------------------------------------------------------------------------------------
def _verdict_pin(verdict, task: str) -> dict:
    pin = {"accepted": bool(verdict.accepted), "check": verdict.check, "reason_start": reason_start(verdict.reason)}
    if verdict.accepted:
        pin["demos"] = [{"steps": int(len(r)), "return": _num(np.sum(np.asarray(r, np.float64))),
                         "reward": values_at(r, pinned_checkpoints(task)), "stage_steps": stage_steps(s)}
                        for r, s in zip(verdict.rewards, verdict.stages)]
    return pin


def gate_attack_pins() -> dict[str, dict]:
    """Every program of the attack-suite test module, through the same gate as its ``gate`` fixture."""
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.recognize.gate import RewardProgramGate
    from tests import test_recognize_gate_attacks as attacks
    from tests.recognize_demos import expert_demos, task_spec

    cfg = dataclasses.replace(load_section("recognize"), cpu_seconds=1, timeout_s=10.0)
    gate = RewardProgramGate.for_task(task_spec(attacks.TASK), expert_demos(attacks.TASK), cfg)
    programs = [(name, source) for name, source, *_ in attacks.ATTACKS] + [("GOOD", attacks.GOOD)]
    pins = {}
    for name, source in programs:
        source = source.replace("CANARY_DIR", CANARY + "_dir").replace("CANARY", CANARY)
        pins[name] = _verdict_pin(gate.check(source), attacks.TASK)
    return pins


def compiled_program_pins(traces: dict[str, dict]) -> dict[str, dict]:
    """The offline compiler's program of every task, gated against that task's headless expert traces."""
    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.recognize.compiler import compile_reward_program
    from robohorizon_nodes.recognize.gate import DemoTrace, RewardProgramGate
    from robohorizon_nodes.sim.tasks import TASKS, make_task

    cfg = load_section("recognize")
    pins = {}
    for name in TASKS:
        spec = make_task(name).spec
        demos = [DemoTrace(tr["state_names"], tr["task_state"], bool(tr["success"][-1]), tr["stage"], key)
                 for key, tr in traces.items() if key.split("/")[0] == name]
        source = compile_reward_program(spec, cfg)
        pin = {"source": source.splitlines()}
        pin.update(_verdict_pin(RewardProgramGate.for_task(spec, demos, cfg).check(source), name))
        pins[name] = pin
    return pins


# ---- KMV-MAE --------------------------------------------------------------------------------------------------
def synthetic_episodes(count: int, steps: int = 30, resolution: int = 64) -> tuple[list, list]:
    """Seeded episodes (uniform uint8 images, 4 views) with two joint stops and one gripper close, so the
    key-horizon segmenter finds several horizons; rewards rise linearly. -> (episodes, rewards)."""
    from robohorizon_nodes.data.episode import EpisodeBuilder

    rng = np.random.default_rng(20240)
    episodes, rewards = [], []
    for i in range(count):
        builder = EpisodeBuilder("synthetic", i, ("a.x", "b.x"))
        for t in range(steps):
            moving = t not in (9, 10, 20, 21)
            builder.add(images=rng.integers(0, 256, (4, resolution, resolution, 3), dtype=np.uint8),
                        joint_pos=rng.normal(size=9), joint_vel=np.full(9, 0.5 if moving else 0.0),
                        gripper_open=1.0 if t < 15 else 0.0, gripper_opening_m=0.08 if t < 15 else 0.02,
                        state=rng.normal(size=2), stage=int(t >= 15), success=t == steps - 1)
        episodes.append(builder.build())
        rewards.append(np.linspace(0.0, 10.0, steps, dtype=np.float32) + i)
    return episodes, rewards


def kmv_mae_pins(run_dir: str | os.PathLike) -> dict:
    import torch

    from robohorizon_nodes.config import load_section
    from robohorizon_nodes.sense.pretrain import KMVMAEPretrainer

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        cfg = load_section("sense", preset="cpu")
        episodes, rewards = synthetic_episodes(3, resolution=cfg.resolution)
        run = KMVMAEPretrainer(cfg, run_dir, episodes[:2], rewards[:2], episodes[2:], rewards[2:])
        params = {}
        for key, value in run.model.state_dict().items():
            v = value.detach().cpu().double()
            params[key] = {"shape": list(v.shape), "mean": _num(v.mean()) if v.numel() else 0.0,
                           "std": _num(v.std()) if v.numel() > 1 else 0.0}
        steps = [run.train_step() for _ in range(KMV_MAE_STEPS)]
    finally:
        torch.set_num_threads(threads)
    return {"seed": cfg.seed, "init_params": params,
            "steps": [{k: _num(v) for k, v in sorted(s.items())} for s in steps]}


# ---- all ------------------------------------------------------------------------------------------------------
def compute_all(run_dir: str | os.PathLike) -> dict:
    traces = expert_traces()
    return {"expert": expert_pins(traces), "expert_episode": expert_episode_pins(),
            "gate_attacks": gate_attack_pins(), "compiled": compiled_program_pins(traces),
            "kmv_mae": kmv_mae_pins(run_dir)}


def _is_int(x) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def differences(expected, actual, where: str = "", tol: Tolerance = Tolerance(), key: str = "") -> list[str]:
    """Every leaf where two pin trees differ by more than ``tol``, as ``path: expected -> actual`` lines."""
    if isinstance(expected, dict) and isinstance(actual, dict):
        out = []
        for k in sorted(set(expected) | set(actual), key=str):
            if k not in actual or k not in expected:
                out.append(f"{where}/{k}: {'missing now' if k not in actual else 'new, not pinned'}")
            else:
                out += differences(expected[k], actual[k], f"{where}/{k}", tol, str(k))
        return out
    if isinstance(expected, list) and isinstance(actual, list):
        if len(expected) != len(actual):
            return [f"{where}: {len(expected)} items -> {len(actual)}"]
        return [d for i, (e, a) in enumerate(zip(expected, actual))
                for d in differences(e, a, f"{where}[{i}]", tol, key)]
    if _is_int(expected) and _is_int(actual) and key in tol.margin_keys:
        ok = abs(expected - actual) <= tol.margin
    elif isinstance(expected, float) and isinstance(actual, (float, int)) and not isinstance(actual, bool):
        ok = (expected == actual or (math.isnan(expected) and math.isnan(actual))
              or abs(actual - expected) <= tol.atol_at(where) + tol.rtol * abs(expected))
    else:
        ok = type(expected) is type(actual) and expected == actual
    return [] if ok else [f"{where}: {expected!r} -> {actual!r}"]


def section_differences(golden: dict, pins: dict) -> list[str]:
    """``differences`` over every section, each with its own tolerance."""
    out = []
    for section in sorted(set(golden) | set(pins)):
        if section not in pins or section not in golden:
            out.append(f"{section}: {'missing now' if section not in pins else 'new, not pinned'}")
        else:
            out += differences(golden[section], pins[section], section, TOLERANCES.get(section, Tolerance()))
    return out


def write_atomically(pins: dict, path: Path) -> None:
    tmp = path.with_suffix(".json.tmp")
    with open(tmp, "w") as f:
        json.dump(pins, f, indent=1, sort_keys=True)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    import tempfile

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--write", action="store_true",
                        help=f"overwrite {GOLDEN_PATH.name} (only for an intended behaviour change)")
    parser.add_argument("--dump", metavar="PATH", help="write the computed pins to PATH (JSON) and compare nothing")
    args = parser.parse_args(argv)
    print("computing behaviour pins (about 20-40 s) ...", file=sys.stderr)
    with tempfile.TemporaryDirectory() as run_dir:
        pins = compute_all(run_dir)
    if args.dump:
        write_atomically(pins, Path(args.dump))
        return 0
    if GOLDEN_PATH.is_file():
        diff = section_differences(json.loads(GOLDEN_PATH.read_text()), pins)
        print("\n".join(diff) if diff else "within tolerance of the stored pins", file=sys.stderr)
    if args.write:
        write_atomically(pins, GOLDEN_PATH)
        print(f"wrote {GOLDEN_PATH}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[2]))   # so `tests.` imports work when run as a script
    sys.exit(main())
