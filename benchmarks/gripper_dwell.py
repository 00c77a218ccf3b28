"""A trained run's held-out success when the executed gripper, once switched, is held for DWELL control steps.

    python benchmarks/gripper_dwell.py RUN_DIR --dwell 10 [--episodes 50] [--seed-base 10000] [--out F.json]

Failed evaluation episodes switch the gripper many times (benchmarks/failure_modes.py: 13-21 times on average on
stack_wine, against 2-3 in successes and 2 in the expert's demos, which stand still 5 or 11 steps while it closes
or opens). If the switching were what loses the grasp, holding each switch for as long as the expert's pauses
would lift success with the same weights. This evaluates RUN_DIR exactly as `robohorizon eval` does (same seeds,
mode actions, the task's step limit), with one change between the policy and the driver: after the executed
gripper command changes, the next DWELL - 1 steps keep it whatever the policy outputs (its xyz is untouched; the
policy's own previous-action input keeps what it chose, which run.sh's actor and BC alone read as xyz only).
Training never sees the change. Compare with the run's own evaluation: benchmarks/paired_evals.py A.json B.json.
Last line: JSON {"dwell": N, "success_rate": ..., "first_stage_rate": ..., "switches_mean": ...}; --out keeps the
whole evaluation record (per episode), with "probe": {"gripper_dwell_steps": N}.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

import robohorizon_nodes.act.actor_cycle as actor_cycle
from robohorizon_nodes.results.run_eval import evaluate_run

OPEN = 1.0   # sim units: every episode starts with the gripper open


class GripperDwell:
    """Wraps control_step.act: the executed gripper holds for ``dwell`` steps after each change."""

    def __init__(self, act, dwell: int):
        self.inner, self.dwell = act, int(dwell)
        self.switches: list[int] = []
        self.new_episode()

    def new_episode(self) -> None:
        self.gripper, self.hold, self.count = OPEN, 0, 0

    def __call__(self, *args, **kwargs) -> np.ndarray:
        action = np.array(self.inner(*args, **kwargs), np.float32)
        if self.hold > 0:
            action[3], self.hold = self.gripper, self.hold - 1
        elif action[3] != self.gripper:
            self.gripper, self.hold, self.count = float(action[3]), self.dwell - 1, self.count + 1
        return action

    def end_episode(self) -> None:
        self.switches.append(self.count)
        self.new_episode()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir")
    parser.add_argument("--dwell", type=int, required=True, help="steps each gripper switch is held (1 = no change)")
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--seed-base", type=int, default=10_000)
    parser.add_argument("--out", help="the evaluation record (JSON) with every episode")
    args = parser.parse_args(argv)
    if args.dwell < 1 or args.episodes < 1:
        parser.error("--dwell and --episodes must be >= 1")
    wrapper = GripperDwell(actor_cycle.act, args.dwell)
    actor_cycle.act = wrapper     # the one call site between policy and driver in both trainers and evaluation

    def done(i, episode):
        print(f"  episode {i + 1}/{args.episodes} seed {episode.seed}: "
              f"{'success' if episode.success.any() else 'failure'}, furthest stage {int(episode.stage.max())}, "
              f"gripper switched {wrapper.count} times", flush=True)
        wrapper.end_episode()

    record = evaluate_run(args.run_dir, episodes=args.episodes, seed_base=args.seed_base, on_episode=done)
    record["probe"] = {"gripper_dwell_steps": args.dwell, "switches": wrapper.switches}
    if args.out:
        with open(args.out, "w") as f:
            json.dump(record, f, indent=1)
    print(f"{args.run_dir}: dwell {args.dwell}: success {100 * record['success_rate']:.0f}% "
          f"(95% {100 * record['success_ci95'][0]:.0f}-{100 * record['success_ci95'][1]:.0f}%), first stage "
          f"{100 * record['first_stage_rate']:.0f}%, gripper switches {np.mean(wrapper.switches):.1f} an episode")
    print(json.dumps({"dwell": args.dwell, "success_rate": record["success_rate"],
                      "first_stage_rate": record["first_stage_rate"],
                      "switches_mean": round(float(np.mean(wrapper.switches)), 2)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
