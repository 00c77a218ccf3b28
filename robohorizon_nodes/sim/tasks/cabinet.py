"""cabinet (FurnitureBench ``cabinet``, paper Appendix "FurnitureBench Tasks", horizon 11): insert the two doors
onto the poles either side of the body, then screw the top on, which locks the doors (they cannot slide up
off their poles any more).

Analogue (docs/sim.md says where and why it differs from FurnitureBench): the body (an open-top carcass with a
threaded collar standing on its floor, ``sim/threads.py``) is fixed to the table, facing the robot; a pole
with a rounded top stands at each front corner, just outside the side walls. Each door (a plate with a hinge
tube of staves along its front edge, 2.5 mm clearance round the pole) stands in a pair of guide blocks on the
table, already facing the way it goes on (the hand has no yaw and no roll, so nothing can be turned or
flipped: FurnitureBench's "flip the body" has no analogue, and the parts are axis-aligned in every layout).
The expert lifts a door by its top edge, lowers its tube onto the pole, and lets go above the body's top, so
the door slides down the pole by gravity. The round top (a disk over the body, the doors' tubes and the
poles; a knob with a dome to hold and press, a spigot below) waits in a parts holder; it is screwed on by
pressing, in two pushes of half a turn each (FurnitureBench's screwing likewise takes several re-grasps).
The seed sets the places (not the yaws).

Stages: grasp_door1 -> align_door1 (tube over pole 1) -> insert_door1 (slid down pole 1) -> the same for
door2 -> grasp_top -> align_top (over the body's collar) -> insert_top (engaged) -> half_screw_top (half a
turn) -> screw_top (seated: the top covers the poles, the doors are locked).
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from robohorizon_nodes.sim import frames
from robohorizon_nodes.sim.shapes import Part, box, body_pose, create_body, cylinder, open_box_parts, sphere
from robohorizon_nodes.sim.task import (Task, Waypoint, gripper_interface, object_interface, position,
                                        predicate_interface)
from robohorizon_nodes.sim.task_spec import Stage, TaskSpec
from robohorizon_nodes.sim.threads import ThreadSpec, collar_parts, create_socket_body
from robohorizon_nodes.sim.waypoints import lift, over, pick, press_in

DOORS = ("door1", "door2")
SIDE = {"door1": 1.0, "door2": -1.0}          # door1 on the body's +y side, door2 on its -y side
# Body (static), frame = the floor's centre; walls from the table to HEIGHT.
BODY_HALF_M, WALL_M, FLOOR_HALF_Z_M, HEIGHT_M = (0.04, 0.06), 0.006, 0.004, 0.09
POLE_RADIUS_M = 0.005
POLE_XY_M = (-BODY_HALF_M[0] - 0.012, BODY_HALF_M[1] + 0.01)     # pole 1; pole 2 mirrored in y
ENTRY_DEPTH_M, TRAVEL_M = 0.008, 0.02
SPIGOT_RADIUS_M, SPIGOT_LENGTH_M = 0.0135, ENTRY_DEPTH_M + TRAVEL_M + 0.006
BORE_M = 0.0165
# Seated, the top's underside rests on the walls: the plate's end of travel is a spigot length below them.
THREAD = ThreadSpec(entry_z_m=HEIGHT_M - FLOOR_HALF_Z_M - SPIGOT_LENGTH_M + TRAVEL_M, travel_m=TRAVEL_M,
                    turns=1.0, bore_radius_m=BORE_M)
# Door, frame = the plate's centre; the hinge tube's axis along its front (-x) edge.
DOOR_HALF_M = (0.036, 0.005, HEIGHT_M / 2)
TUBE_INNER_M, TUBE_WALL_M = 0.0075, 0.003
HINGE_X_M = -DOOR_HALF_M[0] - TUBE_INNER_M - TUBE_WALL_M / 2 + 0.0005
DOOR_MASS_KG = 0.08
# Top, frame = the disk's centre: a knob on top with a dome, a spigot below.
TOP_RADIUS_M, TOP_HALF_Z_M = 0.1, 0.005        # covers the poles and the doors' tubes
# The knob is tall so the open fingers, either side of it while the palm presses the dome, stay above the disk.
KNOB_RADIUS_M, KNOB_LENGTH_M, DOME_RADIUS_M, DOME_RISE_M = 0.011, 0.05, 0.01, 0.005
TOP_MASS_KG = 0.05
# The top's disk has ~50x the bulb's inertia: pressed at 2 mm per step the compliant gear let it turn only
# 3.6 of 6.3 rad over the travel; half that speed keeps up.
PRESS_SPEED_M = 0.001
TOP_TIP_M = (0.0, 0.0, -TOP_HALF_Z_M - SPIGOT_LENGTH_M)
KNOB_GRASP_M = TOP_HALF_Z_M + KNOB_LENGTH_M - 0.012
HOLDER_INNER_HALF_M, HOLDER_WALL_M, HOLDER_HEIGHT_M = 0.02, 0.004, 0.04
PRESSED_FRICTION = 0.05        # the dome the palm presses (a high friction jams the push-screw)
POLE_FRICTION = 0.2            # a door let go over its pole slides down it
ALIGN_RADIUS_M, ALIGN_TILT_RAD, ALIGN_ABOVE_M = 0.006, 0.15, 0.07
INSERT_RADIUS_M, INSERT_Z_M, INSERT_TILT_RAD = 0.004, 0.004, 0.1
PALM_ABOVE_GRASP_M, PRESS_OVERSHOOT_M = 0.037, 0.005
HALF_TURN_RAD, SCREWED_RAD = math.pi, 2.0 * math.pi


def _ring(inner_m: float, wall_m: float, half_z_m: float, centre, n: int, rgba) -> list[Part]:
    half_t = (inner_m + wall_m) * math.tan(math.pi / n) + 0.0005
    r = inner_m + wall_m / 2
    return [box((wall_m / 2, half_t, half_z_m), pos_m=(centre[0] + r * math.cos(a), centre[1] + r * math.sin(a),
                                                      centre[2]), rgba=rgba, euler_rad=(0, 0, a))
            for a in (2 * math.pi * k / n for k in range(n))]


def door_parts(rgba, tube_rgba) -> list[Part]:
    return [box(DOOR_HALF_M, rgba=rgba)] + _ring(TUBE_INNER_M, TUBE_WALL_M, DOOR_HALF_M[2], (HINGE_X_M, 0, 0), 8,
                                                 tube_rgba)


def _door_com_x() -> float:
    parts = door_parts((1, 1, 1, 1), (1, 1, 1, 1))
    volumes = np.array([p.volume_m3() for p in parts])
    return float(np.dot(volumes, [p.pos_m[0] for p in parts]) / volumes.sum())


DOOR_GRASP_M = (_door_com_x(), 0.0, DOOR_HALF_M[2] - 0.012)   # top edge, over the centre of mass: no swing


class Cabinet(Task):
    spec = TaskSpec(
        name="cabinet",
        horizon=11,
        descriptions=("assemble the cabinet", "put both doors on the cabinet's poles, then screw the top on",
                      "insert the two doors onto the poles either side of the body and lock them with the top",
                      "hang the cabinet doors and screw on its top", "build the cabinet from its body, doors and top"),
        objects=("body", "door1", "door2", "top"),
        conditions=(
            "Each door is grasped by its top edge; the top by the knob on its centre.",
            "A part is considered grasped when both fingers touch it while the gripper is closed.",
            "A door is aligned when its hinge tube is within 6 mm of its pole's axis, upright, its bottom at most "
            "7 cm above the pole's top; it is inserted when it has slid all the way down the pole.",
            "The top's thread is engaged when its spigot's tip is on the body's thread plate within 4 mm of the "
            "axis; half screwed at top.screw_rad 3.14; screwed in at 6.28 after the full 20 mm.",
            "The cabinet is assembled when both doors are inserted and the top is screwed on over them.",
        ),
        success_text="Both doors are on their poles and the top is screwed on: four parts assembled.",
        stages=tuple(
            stage for door, pole in (("door1", "pole1"), ("door2", "pole2")) for stage in (
                Stage(f"grasp_{door}", f"grasp {door} by its top edge", done_when=(f"grasped.{door}",),
                      reach=("gripper", door)),
                Stage(f"align_{door}", f"hold {door}'s hinge tube over {pole}", done_when=(f"aligned.{door}",),
                      reach=(f"{door}_hinge", f"{pole}_top")),
                Stage(f"insert_{door}", f"slide {door} down onto {pole}", done_when=(f"inserted.{door}",),
                      reach=(f"{door}_hinge", f"{pole}_foot")))
        ) + (
            Stage("grasp_top", "grasp the cabinet top by its knob", done_when=("grasped.top",),
                  reach=("gripper", "top")),
            Stage("align_top", "hold the top over the body's collar", done_when=("aligned.top",),
                  reach=("top", "top_above_body")),
            Stage("insert_top", "lower the top until its thread engages", done_when=("engaged.top",),
                  reach=("top", "top_on_body")),
            Stage("half_screw_top", "press the top down half a turn", done_when=("half_screwed.top",),
                  reach=("gripper", "top"), joint_target=("top.screw_rad", HALF_TURN_RAD)),
            Stage("screw_top", "press the top all the way down to lock the doors", done_when=("screwed.top",),
                  reach=("gripper", "top"), joint_target=("top.screw_rad", SCREWED_RAD)),
        ),
        max_steps=700,
        state_interface=gripper_interface()
        + object_interface("body", "centre of the cabinet body's floor (fixed to the table)")
        + object_interface("door1", "door1's grasp point on its top edge")
        + object_interface("door2", "door2's grasp point on its top edge")
        + object_interface("top", "centre of the cabinet top's disk")
        + object_interface("door1_hinge", "door1's hinge tube axis, at the door's bottom")
        + object_interface("door2_hinge", "door2's hinge tube axis, at the door's bottom")
        + object_interface("pole1_top", "where door1's hinge point is when aligned over pole1")
        + object_interface("pole2_top", "where door2's hinge point is when aligned over pole2")
        + object_interface("pole1_foot", "where door1's hinge point is when it is all the way down pole1")
        + object_interface("pole2_foot", "where door2's hinge point is when it is all the way down pole2")
        + object_interface("top_above_body", "where the top's centre is when aligned over the body")
        + object_interface("top_on_body", "where the top's centre is when its thread engages")
        + (("top.screw_rad", "rad", "how far the top has turned in its thread (6.28 = screwed in)"),
           ("top.advance_m", "m", "how far the top has advanced down the thread (0.02 = screwed in)"),
           ("door1.tilt_rad", "rad", "angle between door1's axis and world up"),
           ("door2.tilt_rad", "rad", "angle between door2's axis and world up"),
           ("top.tilt_rad", "rad", "angle between the top's axis and world up"))
        + predicate_interface(*(pair for door, pole in (("door1", "pole1"), ("door2", "pole2")) for pair in (
            (f"grasped.{door}", f"{door} is held by both fingers"),
            (f"aligned.{door}", f"{door}'s hinge tube is over {pole}, upright"),
            (f"inserted.{door}", f"{door} is all the way down {pole}"))),
            ("grasped.top", "the top is held by its knob"),
            ("aligned.top", "the top is held over the body's collar"),
            ("engaged.top", "the top's thread has engaged the body's"),
            ("half_screwed.top", "the top has turned at least half a turn in its thread"),
            ("screwed.top", "the top is screwed all the way on"),
            ("locked.doors", "both doors are inserted and the top is screwed on over them")),
    )
    success_when = ("inserted.door1", "inserted.door2", "screwed.top")
    # Deliberate expert faults, for the tests: aim the top off the body's axis; leave the top unpressed.
    insert_offset_m: tuple[float, float] = (0.0, 0.0)
    skip_press: bool = False

    def build(self, scene, rng: np.random.Generator) -> None:
        pb, top = scene.pb, scene.cfg.table_top_z_m
        body_xy = (rng.uniform(0.06, 0.12), rng.uniform(-0.03, 0.03))
        door_xy = {d: (rng.uniform(-0.08, -0.02), SIDE[d] * rng.uniform(0.21, 0.25)) for d in DOORS}
        holder_xy = (rng.uniform(-0.19, -0.15), rng.uniform(-0.03, 0.03))
        wood, dark, metal = (0.62, 0.45, 0.30, 1.0), (0.45, 0.31, 0.20, 1.0), (0.55, 0.55, 0.6, 1.0)
        hx, hy = BODY_HALF_M
        wall_half_z = (HEIGHT_M - 2 * FLOOR_HALF_Z_M) / 2
        wall_z = FLOOR_HALF_Z_M + wall_half_z
        parts = [box((hx, hy, FLOOR_HALF_Z_M), rgba=wood),
                 box((WALL_M / 2, hy, wall_half_z), pos_m=(hx - WALL_M / 2, 0, wall_z), rgba=wood),
                 box((WALL_M / 2, hy, wall_half_z), pos_m=(-hx + WALL_M / 2, 0, wall_z), rgba=wood),
                 box((hx, WALL_M / 2, wall_half_z), pos_m=(0, hy - WALL_M / 2, wall_z), rgba=wood),
                 box((hx, WALL_M / 2, wall_half_z), pos_m=(0, -hy + WALL_M / 2, wall_z), rgba=wood)]
        pole_len = HEIGHT_M - POLE_RADIUS_M
        for s in (1.0, -1.0):
            parts += [cylinder(POLE_RADIUS_M, pole_len, pos_m=(POLE_XY_M[0], s * POLE_XY_M[1],
                                                               pole_len / 2 - FLOOR_HALF_Z_M), rgba=metal),
                      sphere(POLE_RADIUS_M, pos_m=(POLE_XY_M[0], s * POLE_XY_M[1], pole_len - FLOOR_HALF_Z_M),
                             rgba=metal)]
        parts += collar_parts(BORE_M, 0.004, THREAD.entry_z_m + ENTRY_DEPTH_M - FLOOR_HALF_Z_M, FLOOR_HALF_Z_M,
                              metal, lead_in_m=0.004)
        self.bodies["body"], self.thread = create_socket_body(pb, parts, THREAD, (*body_xy, top + FLOOR_HALF_Z_M))
        for link in range(4, 8):    # the poles and their caps (links after the floor's four walls)
            pb.changeDynamics(self.bodies["body"], link, lateralFriction=POLE_FRICTION)
        for door in DOORS:
            x, y = door_xy[door]
            self.bodies[door] = create_body(pb, door_parts((0.80, 0.70, 0.50, 1.0), dark), DOOR_MASS_KG,
                                            (x, y, top + DOOR_HALF_M[2] + 0.001),
                                            lateral_friction=scene.cfg.object_lateral_friction)
            # Two guide blocks either side of the door's back end hold it upright (1 mm clearance).
            guides = [box((0.01, 0.006, 0.015), rgba=dark),
                      box((0.01, 0.006, 0.015), pos_m=(0, -2 * (DOOR_HALF_M[1] + 0.007), 0), rgba=dark)]
            create_body(pb, guides, 0.0, (x + DOOR_HALF_M[0] - 0.012, y + DOOR_HALF_M[1] + 0.007, top + 0.015))
        holder_z = top + 0.003
        self.bodies["holder"] = create_body(pb, open_box_parts(
            HOLDER_INNER_HALF_M, HOLDER_WALL_M, (HOLDER_HEIGHT_M - 0.003) / 2,
            0.003 + (HOLDER_HEIGHT_M - 0.003) / 2, 0.003, metal, metal), 0.0, (*holder_xy, holder_z))
        self.bodies["top"] = create_body(pb, [
            cylinder(TOP_RADIUS_M, 2 * TOP_HALF_Z_M, rgba=wood),
            cylinder(SPIGOT_RADIUS_M, SPIGOT_LENGTH_M, pos_m=(0, 0, -TOP_HALF_Z_M - SPIGOT_LENGTH_M / 2), rgba=metal),
            cylinder(KNOB_RADIUS_M, KNOB_LENGTH_M, pos_m=(0, 0, TOP_HALF_Z_M + KNOB_LENGTH_M / 2), rgba=dark),
            sphere(DOME_RADIUS_M, pos_m=(0, 0, TOP_HALF_Z_M + KNOB_LENGTH_M + DOME_RISE_M - DOME_RADIUS_M), rgba=metal),
        ], TOP_MASS_KG, (*holder_xy, holder_z + HOLDER_HEIGHT_M + TOP_HALF_Z_M + 0.001),
            lateral_friction=scene.cfg.object_lateral_friction)
        pb.changeDynamics(self.bodies["top"], 2, lateralFriction=PRESSED_FRICTION)   # the dome

    def after_physics(self, scene) -> None:
        self.thread.update(self.bodies["top"], TOP_TIP_M)

    # ---- state ------------------------------------------------------------------------------------------------
    def entity_poses(self, scene):
        pb = scene.pb
        body_pos, body_yaw = body_pose(pb, self.bodies["body"])
        floor_z = body_pos[2] - FLOOR_HALF_Z_M
        poses = {"body": (body_pos, body_yaw)}
        for k, door in enumerate(DOORS, 1):
            pos, rot = frames.base_position_and_rotation(pb, self.bodies[door])
            _, yaw = body_pose(pb, self.bodies[door])
            poses[door] = (pos + rot @ np.asarray(DOOR_GRASP_M), yaw)
            poses[f"{door}_hinge"] = (pos + rot @ np.array([HINGE_X_M, 0.0, -DOOR_HALF_M[2]]), yaw)
            pole = body_pos[:2] + [POLE_XY_M[0], SIDE[door] * POLE_XY_M[1]]
            poses[f"pole{k}_top"] = (np.array([*pole, floor_z + HEIGHT_M + 0.03]), body_yaw)
            poses[f"pole{k}_foot"] = (np.array([*pole, floor_z]), body_yaw)
        top_pos, top_yaw = body_pose(pb, self.bodies["top"])
        poses["top"] = (top_pos, top_yaw)
        tip_below = -TOP_TIP_M[2]
        collar_top = body_pos[2] + THREAD.entry_z_m + ENTRY_DEPTH_M
        poses["top_above_body"] = (np.array([*body_pos[:2], collar_top + 0.04 + tip_below]), body_yaw)
        poses["top_on_body"] = (np.array([*body_pos[:2], float(self.thread.plate_top_world()[2]) + tip_below]),
                                body_yaw)
        return poses

    def joint_values(self, scene) -> dict[str, float]:
        out = {"top.screw_rad": self.thread.screw_rad(), "top.advance_m": self.thread.advance_m()}
        for name in DOORS + ("top",):
            out[f"{name}.tilt_rad"] = frames.tilt_rad(scene.pb, self.bodies[name])
        return out

    def predicates(self, scene, state: Mapping[str, float]) -> dict[str, float]:
        out = {}
        for k, door in enumerate(DOORS, 1):
            hinge, foot = position(state, f"{door}_hinge"), position(state, f"pole{k}_foot")
            off = float(np.hypot(*(hinge[:2] - foot[:2])))
            upright = state[f"{door}.tilt_rad"]
            out[f"grasped.{door}"] = float(self.grasped(scene, door))
            out[f"aligned.{door}"] = float(off < ALIGN_RADIUS_M and upright < ALIGN_TILT_RAD
                                           and hinge[2] < foot[2] + HEIGHT_M + ALIGN_ABOVE_M)
            out[f"inserted.{door}"] = float(off < INSERT_RADIUS_M and upright < INSERT_TILT_RAD
                                            and hinge[2] - foot[2] < INSERT_Z_M)
        grasped = self.grasped(scene, "top")
        radial, above, _ = self.thread.alignment(self.bodies["top"], TOP_TIP_M)
        out["grasped.top"] = float(grasped)
        out["aligned.top"] = float(grasped and radial < ALIGN_RADIUS_M and state["top.tilt_rad"] < ALIGN_TILT_RAD
                                   and above < ALIGN_ABOVE_M)
        out["engaged.top"] = float(self.thread.engaged)
        out["half_screwed.top"] = float(self.thread.engaged and state["top.screw_rad"] >= HALF_TURN_RAD)
        out["screwed.top"] = float(self.thread.seated())
        out["locked.doors"] = float(out["screwed.top"] and out["inserted.door1"] and out["inserted.door2"])
        return out

    # ---- expert -----------------------------------------------------------------------------------------------
    def expert_waypoints(self, scene) -> list[Waypoint]:
        state = self.task_state(scene)
        table = scene.cfg.table_top_z_m
        carry_z = table + 0.24
        body_top = state["body.z"] - FLOOR_HALF_Z_M + HEIGHT_M
        waypoints: list[Waypoint] = []
        grasp_above_hinge = DOOR_GRASP_M[2] + DOOR_HALF_M[2]
        hinge_to_grasp_x = DOOR_GRASP_M[0] - HINGE_X_M
        for k, door in enumerate(DOORS, 1):
            grasp = position(state, door)
            align = position(state, f"pole{k}_top") + [hinge_to_grasp_x, 0.0, grasp_above_hinge]
            # Let go with the fingertips 1 cm above the body's top: the door slides the rest of the way.
            release_z = body_top + 0.011 + 0.01
            waypoints += [
                *pick(grasp, carry_z, above_tolerance_m=0.01, tolerance_m=0.004, speed_m=0.012),
                lift(grasp, carry_z, tolerance_m=0.01),
                Waypoint(over(align, carry_z), gripper_open=False, tolerance_m=0.006),
                Waypoint(tuple(align), gripper_open=False, tolerance_m=0.004, speed_m=0.01, pause=True),
                Waypoint(over(align, release_z), gripper_open=False, tolerance_m=0.004, speed_m=0.006),
                Waypoint(over(align, release_z), gripper_open=True),
                Waypoint(over(align, carry_z), gripper_open=True, tolerance_m=0.01),
            ]
        aim = np.array([*self.insert_offset_m, 0.0])
        knob = position(state, "top") + [0.0, 0.0, KNOB_GRASP_M]
        above = position(state, "top_above_body") + aim + [0.0, 0.0, KNOB_GRASP_M]
        engage = position(state, "top_on_body") + aim + [0.0, 0.0, KNOB_GRASP_M - 0.003]
        dome_top = TOP_HALF_Z_M + KNOB_LENGTH_M + DOME_RISE_M
        dome_seated = position(state, "top_on_body")[2] - TRAVEL_M + dome_top
        press_z = dome_seated - PALM_ABOVE_GRASP_M - PRESS_OVERSHOOT_M
        half_press = press_z + TRAVEL_M / 2
        presses = press_in(above, engage, half_press, carry_z, press_speed_m=PRESS_SPEED_M, press=not self.skip_press)
        if not self.skip_press:   # the second push, from half a turn to seated (a stage end of its own)
            presses.insert(-1, Waypoint(over(engage, press_z), gripper_open=True, speed_m=PRESS_SPEED_M,
                                        tolerance_m=0.003, pause=True))
        waypoints += [
            *pick(knob, carry_z, above_tolerance_m=0.01, tolerance_m=0.005, speed_m=0.012),
            lift(knob, carry_z, tolerance_m=0.01),
            Waypoint(over(above, carry_z), gripper_open=False, tolerance_m=0.006),
            *presses,
        ]
        return waypoints
