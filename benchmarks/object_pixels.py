"""How many pixels of each camera view the task's objects cover at the start of held-out episodes.

    python benchmarks/object_pixels.py [--tasks take_umbrella_out_of_stand,phone_on_base,...] [--seeds 20]
        [--seed-base 10000] [--views front,wrist] [--resolutions 64 128]

The policy acts from the front view at the sim's resolution (64 px in the cpu preset); an object a few pixels
wide there is hard to locate from the frozen tokens however well they reconstruct. For each task and each of the
``--seeds`` held-out scene seeds (the evaluation's, ``--seed-base`` + i), the scene is reset as an evaluation
episode starts and the view's segmentation is rendered (PyBullet's TinyRenderer, the same view and projection as
the RGB images): per object of the task, the number of pixels it covers (mean, min and max over seeds) and the
share of seeds where it is not visible at all. The first stage's object (what the gripper must reach first) is
marked ``*``. Several resolutions are measured side by side on the same scenes.
Last line: JSON {"pixels": {task: {view: {resolution: {object: mean}}}}, "invisible": {...}, "first_object": {...}}.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from robohorizon_nodes.config import load_section
from robohorizon_nodes.sim.scene import Scene
from robohorizon_nodes.sim.tasks import make_task

SHORT_TASKS = ("phone_on_base", "take_umbrella_out_of_stand", "put_rubbish_in_bin", "stack_wine",
               "put_item_in_drawer")


def first_object(task) -> str | None:
    """The entity the first stage brings the gripper to, when the stage says so."""
    reach = task.spec.stages[0].reach
    if reach and "gripper" in reach:
        other = [r for r in reach if r != "gripper"]
        return other[0] if other else None
    return None


def measure(task_name: str, seeds: list[int], views: list[str], resolutions: list[int]) -> dict:
    scene = Scene(load_section("sim", preset="cpu"))
    counts: dict[str, dict[int, dict[str, list[int]]]] = {v: {r: {} for r in resolutions} for v in views}
    try:
        for seed in seeds:
            scene.reset(task_name, seed, render=False)
            task = scene.task
            hand = scene.robot.hand_pose()
            for view in views:
                for res in resolutions:
                    ids = scene.cameras.body_ids(view, *hand, resolution=res)
                    for name in task.spec.objects:
                        body = task.bodies.get(name)
                        if body is None:
                            continue
                        counts[view][res].setdefault(name, []).append(int(np.count_nonzero(ids == body)))
        return {"counts": counts, "first": first_object(scene.task)}
    finally:
        scene.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tasks", default=",".join(SHORT_TASKS))
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--seed-base", type=int, default=10_000)
    parser.add_argument("--views", default="front")
    parser.add_argument("--resolutions", type=int, nargs="+", default=[64, 128])
    args = parser.parse_args(argv)
    tasks = [t for t in args.tasks.split(",") if t]
    for t in tasks:
        make_task(t)                                   # an unknown name fails here, before any rendering
    if args.seeds < 1 or any(r < 16 or r > 512 for r in args.resolutions):
        parser.error("--seeds must be >= 1 and each resolution within 16..512")
    seeds = [args.seed_base + i for i in range(args.seeds)]
    views = [v for v in args.views.split(",") if v]
    out = {"pixels": {}, "invisible": {}, "first_object": {}, "seeds": [seeds[0], seeds[-1]]}
    for t in tasks:
        m = measure(t, seeds, views, args.resolutions)
        out["first_object"][t] = m["first"]
        out["pixels"][t], out["invisible"][t] = {}, {}
        for view in views:
            out["pixels"][t][view], out["invisible"][t][view] = {}, {}
            for res in args.resolutions:
                row_px, row_inv = {}, {}
                print(f"{t:28s} {view:6s} {res:4d} px:", end="")
                for name, c in m["counts"][view][res].items():
                    a = np.asarray(c)
                    row_px[name], row_inv[name] = round(float(a.mean()), 1), round(float(np.mean(a == 0)), 3)
                    first = m["first"] or ""
                    mark = "*" if first == name or first.startswith(name + "_") else ""   # umbrella_handle
                    print(f"  {name}{mark} {a.mean():.1f} ({a.min()}-{a.max()}, unseen {100 * np.mean(a == 0):.0f}%)",
                          end="")
                print(flush=True)
                out["pixels"][t][view][res], out["invisible"][t][view][res] = row_px, row_inv
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
