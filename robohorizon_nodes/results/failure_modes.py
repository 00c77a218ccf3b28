"""Where failed evaluation episodes end, from the privileged task state the episode carries (never seen by the
policy): which stage stopped them, whether the object was still held, how far the next stage's pair was apart.

    modes = [episode_mode(ep, spec.stages) for ep in episodes]      # one dict per episode
    rows = summarize_modes(modes)                                   # one row per (furthest stage, mode)

A failed episode's mode, at its furthest stage k (the first k stages done, stage k+1 not):
    never_grasped   no ``grasped.*`` predicate was 1 at any step
    lost_grasp      something was held at some step, and nothing is held at the end
    holding_at_end  a ``grasped.*`` predicate is 1 at the last step
    no_grasp_state  the task has no ``grasped.*`` predicate (articulated stages): only distances are told
Distances are between stage k+1's ``reach`` pair (e.g. the phone and the base) in metres: at the last step, and
the smallest after stage k was reached. ``motion_end`` is the mean length of the last ``tail`` xyz actions, in
metres per step as the episode records them (the sim's limit is ``max_delta_m`` per axis; the expert averages
~1.4 cm a step): near 0 means the arm stopped; ``net_motion_end`` is the length of their sum divided by ``tail``,
so much smaller than ``motion_end`` means the arm goes back and forth. Successful episodes get mode ``success``.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from robohorizon_nodes.data.episode import Episode
from robohorizon_nodes.sim.task_spec import Stage

MODES = ("success", "never_grasped", "lost_grasp", "holding_at_end", "no_grasp_state")


def _position(episode: Episode, name: str) -> np.ndarray | None:
    """(T, 3) positions of entity ``name`` from the state columns ``name.x/y/z``; None if the state lacks them."""
    cols = [f"{name}.{axis}" for axis in "xyz"]
    if not all(c in episode.state_names for c in cols):
        return None
    return episode.state[:, [episode.state_names.index(c) for c in cols]].astype(np.float64)


def episode_mode(episode: Episode, stages: Sequence[Stage], tail: int = 30) -> dict:
    """One episode's summary: seed, success, furthest stage, mode (module docstring), steps, distances of the next
    stage's reach pair (None where there is no next stage or no pair), grasps gained / lost, gripper toggles and the
    arm's motion over its last ``tail`` actions."""
    if tail < 1:
        raise ValueError(f"tail must be >= 1, got {tail}")
    names = episode.state_names
    grasp_cols = [i for i, n in enumerate(names) if n.startswith("grasped.")]
    held = (episode.state[:, grasp_cols] > 0.5).any(axis=1) if grasp_cols else np.zeros(len(episode), bool)
    stage = episode.stage.astype(np.int64)
    furthest = int(stage.max())
    reached_at = int(np.argmax(stage >= furthest))     # first step with the furthest stage done
    success = bool(episode.success.any())
    out = {"seed": int(episode.seed), "success": success, "furthest_stage": furthest, "steps": len(episode) - 1,
           "grasps_gained": int(np.sum(held[1:] & ~held[:-1])), "grasps_lost": int(np.sum(~held[1:] & held[:-1])),
           "held_at_end": bool(held[-1]),
           "gripper_toggles": int(np.sum(np.abs(np.diff(episode.gripper_open.astype(np.float64))) > 0.5))}
    xyz = episode.action[:-1, :3].astype(np.float64)    # the last row is zeros: no action after the final step
    out["motion_end"] = float(np.linalg.norm(xyz[-tail:], axis=1).mean()) if len(xyz) else 0.0
    out["net_motion_end"] = float(np.linalg.norm(xyz[-tail:].sum(axis=0)) / len(xyz[-tail:])) if len(xyz) else 0.0
    out["reach_pair"], out["reach_end_m"], out["reach_min_m"] = None, None, None
    if 0 <= furthest < len(stages) and stages[furthest].reach is not None:   # stage -1: not labelled
        a, b = (_position(episode, n) for n in stages[furthest].reach)
        if a is not None and b is not None:
            dist = np.linalg.norm(a - b, axis=1)
            out["reach_pair"] = list(stages[furthest].reach)
            out["reach_end_m"] = float(dist[-1])
            out["reach_min_m"] = float(dist[reached_at:].min())
    if success:
        mode = "success"
    elif not grasp_cols:
        mode = "no_grasp_state"
    elif held[-1]:
        mode = "holding_at_end"
    elif held.any():    # held at some step (before or after the furthest stage was reached), not at the end
        mode = "lost_grasp"
    else:
        mode = "never_grasped"
    out["mode"] = mode
    return out


def _mean(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else None


def summarize_modes(modes: Sequence[dict]) -> list[dict]:
    """One row per (furthest stage, mode), in stage then MODES order: count, share of all episodes, the means of
    the distances, motion, toggles and grasps, and the seeds."""
    groups: dict[tuple[int, str], list[dict]] = {}
    for m in modes:
        groups.setdefault((m["furthest_stage"], m["mode"]), []).append(m)
    rows = []
    for (stage, mode), group in sorted(groups.items(), key=lambda kv: (kv[0][0], MODES.index(kv[0][1]))):
        rows.append({"furthest_stage": stage, "mode": mode, "count": len(group), "share": len(group) / len(modes),
                     "reach_pair": group[0]["reach_pair"],
                     "reach_end_m": _mean([g["reach_end_m"] for g in group]),
                     "reach_min_m": _mean([g["reach_min_m"] for g in group]),
                     "motion_end": _mean([g["motion_end"] for g in group]),
                     "net_motion_end": _mean([g["net_motion_end"] for g in group]),
                     "gripper_toggles": _mean([g["gripper_toggles"] for g in group]),
                     "grasps_gained": _mean([g["grasps_gained"] for g in group]),
                     "seeds": [g["seed"] for g in group]})
    return rows
