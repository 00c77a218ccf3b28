"""List the simulated tasks with their paper horizon, stages and natural-language descriptions.

Example:
    robohorizon tasks                 # all tasks
    robohorizon tasks --task stack_wine --interface   # one task, with its privileged task-state interface
    robohorizon tasks --json          # machine-readable
"""

from __future__ import annotations

import argparse
import dataclasses
import json


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--task", action="append", default=None, metavar="T",
                        help="show only this task (repeatable); default: every registered task")
    parser.add_argument("--interface", action="store_true",
                        help="also print the task-state interface (name, unit, meaning) of each task")
    parser.add_argument("--json", action="store_true", help="print the task specs as one JSON document")


def run(args: argparse.Namespace) -> int:
    from robohorizon_nodes.sim.tasks import TASKS, task_class

    specs = [task_class(n).spec for n in args.task or list(TASKS)]  # an unknown name: exit 2 in cli.main
    if args.json:
        print(json.dumps([dataclasses.asdict(s) for s in specs], indent=2))
        return 0
    for spec in specs:
        print(f"{spec.name}  (horizon {spec.horizon}, max {spec.max_steps} steps)")
        print(f"  success: {spec.success_text}")
        for i, stage in enumerate(spec.stages, 1):
            shaping = f"; reach {stage.reach[0]} -> {stage.reach[1]}" if stage.reach else ""
            if stage.joint_target:
                shaping += f"; {stage.joint_target[0]} -> {stage.joint_target[1]}"
            print(f"  stage {i}: {stage.name}: {stage.description}  [done when {' or '.join(stage.done_when)}"
                  f"{shaping}]")
        print("  descriptions: " + " | ".join(spec.descriptions))
        if args.interface:
            for name, unit, meaning in spec.state_interface:
                print(f"    {name:28s} {unit:5s} {meaning}")
        print()
    return 0
