"""Waypoint sequences the scripted experts are built from (world frame, metres, the top-down hand).

    pick(grasp, above_z)                 over the grasp point, straight down to it, close the fingers
    lift(grasp, z)                       straight up with the fingers closed
    place(release, above_z)              held: over the release point, down to it, open, back up
    pick_and_place(grasp, release, z)    pick -> lift to z -> carry at z -> place, all moves between places at z
    straight_line(start, end, step)      many short waypoints along a segment (pulling a drawer, sliding a door)
    press_in(align, engage, press_z, z)  held part into a push-screw socket: align, engage, let go, palm-press

Every sequence moves vertically onto the object and away from it: the expert clips each axis of its step
separately, so a diagonal approach would sweep the open fingers sideways through neighbours and walls.
The defaults (wait until within 6 mm of the grasp point, 8 mm of the release point, 1.5 cm per step on the
last descent) are the values every task's expert used before they were collected here.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from robohorizon_nodes.sim.task import Waypoint


def over(point_m: Sequence[float], z_m: float) -> tuple[float, float, float]:
    """The point above (or below) ``point_m`` at height ``z_m``."""
    return (point_m[0], point_m[1], z_m)


def pick(grasp_m: Sequence[float], above_z_m: float, *, above_tolerance_m: float | None = None,
         tolerance_m: float = 0.006, speed_m: float = 0.015) -> list[Waypoint]:
    """Open hand over the grasp point at ``above_z_m``, down to it at ``speed_m`` per step, waiting until within
    ``tolerance_m`` (a grasp closed early lands on the object's edge), then close the fingers."""
    grasp = tuple(grasp_m)
    return [Waypoint(over(grasp, above_z_m), tolerance_m=above_tolerance_m),
            Waypoint(grasp, tolerance_m=tolerance_m, speed_m=speed_m),
            Waypoint(grasp, gripper_open=False)]


def lift(grasp_m: Sequence[float], z_m: float, **waypoint_kwargs) -> Waypoint:
    """Straight up (fingers closed) from the grasp point to height ``z_m``; keywords go to the waypoint."""
    return Waypoint(over(grasp_m, z_m), gripper_open=False, **waypoint_kwargs)


def place(release_m: Sequence[float], above_z_m: float, *, above_tolerance_m: float | None = 0.01,
          tolerance_m: float = 0.008, speed_m: float = 0.015, retreat_m: Sequence[float] | None = None,
          retreat_tolerance_m: float | None = 0.01) -> list[Waypoint]:
    """Held object: over the release point at ``above_z_m``, down until within ``tolerance_m``, open, then
    back up to ``retreat_m`` (default: over the release point at ``above_z_m``)."""
    release = tuple(release_m)
    retreat = over(release, above_z_m) if retreat_m is None else tuple(retreat_m)
    return [Waypoint(over(release, above_z_m), gripper_open=False, tolerance_m=above_tolerance_m),
            Waypoint(release, gripper_open=False, tolerance_m=tolerance_m, speed_m=speed_m),
            Waypoint(release, gripper_open=True),
            Waypoint(retreat, gripper_open=True, tolerance_m=retreat_tolerance_m)]


def pick_and_place(grasp_m: Sequence[float], release_m: Sequence[float], carry_z_m: float) -> list[Waypoint]:
    """Pick at ``grasp_m`` and set down at ``release_m``, travelling at ``carry_z_m`` (above every wall and rim
    on the way) and waiting at each corner of the path until the hand is within 1 cm of it."""
    return ([*pick(grasp_m, carry_z_m, above_tolerance_m=0.01), lift(grasp_m, carry_z_m, tolerance_m=0.01)]
            + place(release_m, carry_z_m))


def straight_line(start_m: Sequence[float], end_m: Sequence[float], step_m: float,
                  **waypoint_kwargs) -> list[Waypoint]:
    """Waypoints every ``step_m`` along the straight segment start -> end (start excluded). The expert clips
    each axis separately, so one far waypoint would be approached along a bent path; pulling a drawer or a
    door needs the straight one. The keyword arguments (gripper_open, ...) go to every waypoint, except
    ``tolerance_m`` and ``pause``, which go to the last one only."""
    start, end = np.asarray(start_m, float), np.asarray(end_m, float)
    n = max(1, int(math.ceil(float(np.linalg.norm(end - start)) / step_m)))
    last = dict(waypoint_kwargs)
    inner = {k: v for k, v in waypoint_kwargs.items() if k not in ("tolerance_m", "pause")}
    points = [start + (end - start) * (i / n) for i in range(1, n + 1)]
    return [Waypoint(tuple(pt), **(last if i == n - 1 else inner)) for i, pt in enumerate(points)]


def press_in(align_m: Sequence[float], engage_m: Sequence[float], press_z_m: float, retreat_z_m: float, *,
             insert_speed_m: float = 0.004, press_speed_m: float = 0.002, press: bool = True) -> list[Waypoint]:
    """Screw a held part into a push-screw socket (``sim/threads.py``): stop with it over the socket at
    ``align_m`` (a stage end), lower it slowly to ``engage_m`` (its tip on the thread plate: the thread
    engages), let go, back up 5 cm, then press down on its top with the palm (the open fingers either side) to
    grasp-point height ``press_z_m`` (a stage end) and go up to ``retreat_z_m``. ``press=False`` leaves the
    part engaged but unscrewed (a deliberate fault, for tests)."""
    engage = tuple(engage_m)
    clear = over(engage, engage[2] + 0.05)
    out = [Waypoint(tuple(align_m), gripper_open=False, tolerance_m=0.004, speed_m=0.01, pause=True),
           Waypoint(engage, gripper_open=False, tolerance_m=0.004, speed_m=insert_speed_m),
           Waypoint(engage, gripper_open=True),
           Waypoint(clear, gripper_open=True, tolerance_m=0.008)]
    if press:
        out.append(Waypoint(over(engage, press_z_m), gripper_open=True, speed_m=press_speed_m, tolerance_m=0.003,
                            pause=True))
    return out + [Waypoint(over(engage, retreat_z_m), gripper_open=True, tolerance_m=0.01)]
