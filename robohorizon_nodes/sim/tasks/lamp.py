"""lamp (FurnitureBench ``lamp``, paper Appendix "FurnitureBench Tasks", horizon 7): screw the light bulb into
the lamp base, then put the lamp hood on over it.

Analogue (docs/sim.md says where and why it differs from FurnitureBench): the base is a heavy disk fixed to
the table with a threaded collar on top (``sim/threads.py``); the bulb (a brass screw base under a glass
sphere) stands on the table; the hood (a round shade of staves under a top plate, with a knob to hold it by)
stands on the table. The bulb is screwed in by pressing, not turning (the action space has no yaw): carried
over the collar, lowered in until its tip lands on the thread plate (the thread engages only if the tip is
within 4 mm of the axis and the bulb within 0.12 rad of upright, else it sits on the rim), released, then
pushed down with the palm (open fingers either side); the thread turns it one full turn over 20 mm. The hood's
skirt then rests on the base only if the bulb is screwed all the way in (an unscrewed bulb holds it 13 mm too high).
The seed sets the three parts' places and yaws.

Stages: grasp_bulb -> align_bulb (held over the collar) -> insert_bulb (thread engaged) -> screw_bulb (seated)
-> grasp_hood -> align_hood (held over the lamp) -> place_hood (seated, released).
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from robohorizon_nodes.sim import frames
from robohorizon_nodes.sim.placement import random_side
from robohorizon_nodes.sim.shapes import box, body_pose, create_body, cylinder, sphere
from robohorizon_nodes.sim.task import (Task, Waypoint, gripper_interface, object_interface, position,
                                        predicate_interface)
from robohorizon_nodes.sim.task_spec import Stage, TaskSpec
from robohorizon_nodes.sim.threads import ThreadSpec, collar_parts, create_socket_body
from robohorizon_nodes.sim.waypoints import lift, over, pick, press_in

# Lamp base (static), in its frame (the disk's centre).
BASE_RADIUS_M, BASE_HALF_Z_M = 0.06, 0.01
BORE_RADIUS_M, COLLAR_WALL_M, COLLAR_HEIGHT_M = 0.017, 0.004, 0.035
COLLAR_TOP_Z_M = BASE_HALF_Z_M + COLLAR_HEIGHT_M
THREAD = ThreadSpec(entry_z_m=COLLAR_TOP_Z_M - 0.008, travel_m=0.02, turns=1.0, bore_radius_m=BORE_RADIUS_M)
SCREWED_RAD = 2.0 * math.pi * THREAD.turns
# Bulb, in its frame (the screw base's centre): brass cylinder, glass sphere above.
SCREW_RADIUS_M, SCREW_HALF_M = 0.013, 0.015
GLASS_RADIUS_M, GLASS_Z_M = 0.024, 0.035
BULB_MASS_KG = 0.05
GLASS_FRICTION = 0.1
BULB_TIP_M = (0.0, 0.0, -SCREW_HALF_M)
# Hood, in its frame (the top plate's centre): plate, a skirt of staves, a knob on top.
HOOD_RADIUS_M, PLATE_HALF_Z_M = 0.045, 0.003
SKIRT_INNER_M, SKIRT_WALL_M, SKIRT_LENGTH_M, SKIRT_STAVES = 0.040, 0.004, 0.086, 12
KNOB_RADIUS_M, KNOB_LENGTH_M = 0.011, 0.035
HOOD_MASS_KG = 0.06
HOOD_BOTTOM_M = -PLATE_HALF_Z_M - SKIRT_LENGTH_M          # skirt bottom in the hood frame
KNOB_GRASP_M = PLATE_HALF_Z_M + KNOB_LENGTH_M - 0.012      # grasp 12 mm below the knob top: palm clears it
# Tolerances of the predicates (measured facts: the expert seats the hood within ~2 mm).
ALIGN_RADIUS_M, ALIGN_TILT_RAD, ALIGN_ABOVE_M = 0.006, 0.15, 0.07
SEAT_RADIUS_M, SEAT_Z_M, SEAT_TILT_RAD = 0.01, 0.005, 0.1
# Expert heights.
ALIGN_TIP_ABOVE_COLLAR_M = 0.04
HOOD_ALIGN_ABOVE_M = 0.04
# The hand's underside is ~0.037 m above the grasp point (FINDINGS). The palm presses, not the closed
# fingertips: two fingertip pads with friction anchors held the glass from turning and the thread jammed
# (turned 0.4 of 6.3 rad over a 14 mm push, at glass friction 0.1 and 0.4 alike).
PALM_ABOVE_GRASP_M = 0.037
PRESS_OVERSHOOT_M = 0.004
PRESS_SPEED_M = 0.002             # per control step: slow enough for the compliant gear to keep up


class Lamp(Task):
    spec = TaskSpec(
        name="lamp",
        horizon=7,
        descriptions=("assemble the lamp", "screw the light bulb into the lamp base and put the hood on it",
                      "put the bulb in the lamp and cover it with the lamp hood",
                      "screw in the bulb, then place the shade on top of the lamp",
                      "build the lamp from its base, bulb and hood"),
        objects=("lamp_base", "bulb", "hood"),
        conditions=(
            "The bulb is grasped at its glass sphere; the hood is grasped by the knob on its top.",
            "A part is considered grasped when both fingers touch it while the gripper is closed.",
            "The bulb is aligned when it is held within 6 mm of the base's axis, upright, at most 7 cm above "
            "the thread plate.",
            "The bulb's thread is engaged when its tip is on the thread plate within 4 mm of the axis; it is "
            "screwed in when pressed down the full 20 mm of the thread (bulb.screw_rad about 6.28, one turn).",
            "The hood is on the lamp when it rests on the base, released, centred within 1 cm, with the bulb "
            "screwed in underneath.",
        ),
        success_text="The bulb is screwed into the base and the hood is on the lamp: three parts assembled.",
        stages=(
            Stage("grasp_bulb", "grasp the light bulb", done_when=("grasped.bulb",), reach=("gripper", "bulb")),
            Stage("align_bulb", "hold the bulb upright over the base's socket", done_when=("aligned.bulb",),
                  reach=("bulb", "bulb_above_socket")),
            Stage("insert_bulb", "lower the bulb into the socket until its thread engages",
                  done_when=("engaged.bulb",), reach=("bulb", "bulb_in_socket")),
            Stage("screw_bulb", "press the bulb down to screw it in", done_when=("screwed.bulb",),
                  reach=("gripper", "bulb"), joint_target=("bulb.screw_rad", SCREWED_RAD)),
            Stage("grasp_hood", "grasp the lamp hood by its knob", done_when=("grasped.hood",),
                  reach=("gripper", "hood")),
            Stage("align_hood", "hold the hood over the lamp", done_when=("aligned.hood",),
                  reach=("hood", "hood_above_lamp")),
            Stage("place_hood", "lower the hood onto the lamp and let go", done_when=("on.hood.lamp",),
                  reach=("hood", "hood_seat")),
        ),
        max_steps=450,
        state_interface=gripper_interface()
        + object_interface("lamp_base", "centre of the lamp base's disk (fixed to the table)")
        + object_interface("bulb", "centre of the bulb's glass sphere (where it is grasped)")
        + object_interface("hood", "centre of the hood's top plate (the knob above is grasped)")
        + object_interface("bulb_above_socket", "where the bulb's centre is when it is aligned over the socket")
        + object_interface("bulb_in_socket", "where the bulb's centre is when its thread engages")
        + object_interface("hood_above_lamp", "where the hood's centre is when held over the lamp")
        + object_interface("hood_seat", "where the hood's centre is when it rests on the assembled lamp")
        + (("bulb.screw_rad", "rad", "how far the bulb has turned in its thread (one turn = 6.28 = screwed in)"),
           ("bulb.advance_m", "m", "how far the bulb has advanced down the thread (0.02 = screwed in)"),
           ("bulb.tilt_rad", "rad", "angle between the bulb's axis and world up"),
           ("hood.tilt_rad", "rad", "angle between the hood's axis and world up"))
        + predicate_interface(("grasped.bulb", "the bulb is held by both fingers"),
                              ("aligned.bulb", "the bulb is held upright over the socket"),
                              ("engaged.bulb", "the bulb's thread has engaged the socket's"),
                              ("screwed.bulb", "the bulb is screwed all the way in"),
                              ("grasped.hood", "the hood is held by its knob"),
                              ("aligned.hood", "the hood is held over the lamp"),
                              ("on.hood.lamp", "the hood rests on the lamp over the screwed-in bulb, released")),
    )
    success_when = ("screwed.bulb", "on.hood.lamp")
    # Deliberate expert faults, for the tests: aim off the socket's axis; leave the bulb unpressed.
    insert_offset_m: tuple[float, float] = (0.0, 0.0)
    skip_press: bool = False

    def build(self, scene, rng: np.random.Generator) -> None:
        pb, top = scene.pb, scene.cfg.table_top_z_m
        side = random_side(rng)
        base_xy = (rng.uniform(-0.02, 0.08), rng.uniform(-0.05, 0.05))
        bulb_xy = (rng.uniform(-0.10, 0.05), side * rng.uniform(0.15, 0.22))
        hood_xy = (rng.uniform(-0.05, 0.10), -side * rng.uniform(0.17, 0.24))
        yaws = rng.uniform(-np.pi, np.pi, size=3)
        dark, brass = (0.20, 0.22, 0.25, 1.0), (0.80, 0.62, 0.25, 1.0)
        base_parts = [cylinder(BASE_RADIUS_M, 2 * BASE_HALF_Z_M, rgba=dark)] + collar_parts(
            BORE_RADIUS_M, COLLAR_WALL_M, COLLAR_HEIGHT_M, BASE_HALF_Z_M, (0.55, 0.55, 0.6, 1.0))
        self.bodies["lamp_base"], self.thread = create_socket_body(
            pb, base_parts, THREAD, (*base_xy, top + BASE_HALF_Z_M), yaw_rad=float(yaws[0]))
        self.bodies["bulb"] = create_body(pb, [
            cylinder(SCREW_RADIUS_M, 2 * SCREW_HALF_M, rgba=brass),
            sphere(GLASS_RADIUS_M, pos_m=(0, 0, GLASS_Z_M), rgba=(0.95, 0.93, 0.75, 1.0)),
            box((0.004, 0.0015, 0.012), pos_m=(0, SCREW_RADIUS_M - 0.001, 0), rgba=dark),   # shows the bulb turning
        ], BULB_MASS_KG, (*bulb_xy, top + SCREW_HALF_M + 0.001), yaw_rad=float(yaws[1]),
            lateral_friction=scene.cfg.object_lateral_friction)
        # Glass is slippery (the grasp still holds it: 40 N per finger).
        pb.changeDynamics(self.bodies["bulb"], 0, lateralFriction=GLASS_FRICTION)
        stave_half_t = (SKIRT_INNER_M + SKIRT_WALL_M) * math.tan(math.pi / SKIRT_STAVES) + 0.0005
        skirt_r, skirt_z = SKIRT_INNER_M + SKIRT_WALL_M / 2, -PLATE_HALF_Z_M - SKIRT_LENGTH_M / 2
        shade = (0.85, 0.35, 0.25, 1.0)
        hood_parts = [cylinder(HOOD_RADIUS_M, 2 * PLATE_HALF_Z_M, rgba=shade),
                      cylinder(KNOB_RADIUS_M, KNOB_LENGTH_M, pos_m=(0, 0, PLATE_HALF_Z_M + KNOB_LENGTH_M / 2),
                               rgba=dark)]
        hood_parts += [box((SKIRT_WALL_M / 2, stave_half_t, SKIRT_LENGTH_M / 2),
                           pos_m=(skirt_r * math.cos(a), skirt_r * math.sin(a), skirt_z), rgba=shade,
                           euler_rad=(0, 0, a))
                       for a in (2 * math.pi * k / SKIRT_STAVES for k in range(SKIRT_STAVES))]
        self.bodies["hood"] = create_body(pb, hood_parts, HOOD_MASS_KG, (*hood_xy, top - HOOD_BOTTOM_M + 0.001),
                                          yaw_rad=float(yaws[2]), lateral_friction=scene.cfg.object_lateral_friction)

    def after_physics(self, scene) -> None:
        self.thread.update(self.bodies["bulb"], BULB_TIP_M)

    # ---- state ------------------------------------------------------------------------------------------------
    def entity_poses(self, scene):
        pb = scene.pb
        base_pos, base_yaw = body_pose(pb, self.bodies["lamp_base"])
        bulb_pos, rot = frames.base_position_and_rotation(pb, self.bodies["bulb"])
        _, bulb_yaw = body_pose(pb, self.bodies["bulb"])
        hood_pos, hood_yaw = body_pose(pb, self.bodies["hood"])
        axis_xy = base_pos[:2]
        top = base_pos[2] - BASE_HALF_Z_M
        glass_above_tip = GLASS_Z_M - BULB_TIP_M[2]
        plate_entry = base_pos[2] + THREAD.entry_z_m
        hood_seat_z = top + 2 * BASE_HALF_Z_M - HOOD_BOTTOM_M
        return {
            "lamp_base": (base_pos, base_yaw),
            "bulb": (bulb_pos + rot[:, 2] * GLASS_Z_M, bulb_yaw),
            "hood": (hood_pos, hood_yaw),
            "bulb_above_socket": (np.array([*axis_xy, base_pos[2] + COLLAR_TOP_Z_M + ALIGN_TIP_ABOVE_COLLAR_M
                                            + glass_above_tip]), base_yaw),
            "bulb_in_socket": (np.array([*axis_xy, plate_entry + glass_above_tip]), base_yaw),
            "hood_above_lamp": (np.array([*axis_xy, hood_seat_z + HOOD_ALIGN_ABOVE_M]), base_yaw),
            "hood_seat": (np.array([*axis_xy, hood_seat_z]), base_yaw),
        }

    def joint_values(self, scene) -> dict[str, float]:
        tilts = {f"{name}.tilt_rad": frames.tilt_rad(scene.pb, self.bodies[name]) for name in ("bulb", "hood")}
        return {"bulb.screw_rad": self.thread.screw_rad(), "bulb.advance_m": self.thread.advance_m(), **tilts}

    def predicates(self, scene, state: Mapping[str, float]) -> dict[str, float]:
        grasped_bulb, grasped_hood = self.grasped(scene, "bulb"), self.grasped(scene, "hood")
        radial, above, tilt = self.thread.alignment(self.bodies["bulb"], BULB_TIP_M)
        aligned_bulb = grasped_bulb and radial < ALIGN_RADIUS_M and tilt < ALIGN_TILT_RAD and above < ALIGN_ABOVE_M
        hood_off = float(np.hypot(state["hood.x"] - state["hood_seat.x"], state["hood.y"] - state["hood_seat.y"]))
        hood_dz = state["hood.z"] - state["hood_seat.z"]
        aligned_hood = (grasped_hood and hood_off < SEAT_RADIUS_M and state["hood.tilt_rad"] < ALIGN_TILT_RAD
                        and -SEAT_Z_M < hood_dz < HOOD_ALIGN_ABOVE_M + 0.03)
        on_hood = (not grasped_hood and hood_off < SEAT_RADIUS_M and abs(hood_dz) < SEAT_Z_M
                   and state["hood.tilt_rad"] < SEAT_TILT_RAD)
        return {"grasped.bulb": float(grasped_bulb), "aligned.bulb": float(aligned_bulb),
                "engaged.bulb": float(self.thread.engaged), "screwed.bulb": float(self.thread.seated()),
                "grasped.hood": float(grasped_hood), "aligned.hood": float(aligned_hood),
                "on.hood.lamp": float(on_hood)}

    # ---- expert -----------------------------------------------------------------------------------------------
    def expert_waypoints(self, scene) -> list[Waypoint]:
        state = self.task_state(scene)
        top = scene.cfg.table_top_z_m
        bulb = position(state, "bulb")
        aim = np.array([*self.insert_offset_m, 0.0])
        above_socket = position(state, "bulb_above_socket") + aim
        in_socket = position(state, "bulb_in_socket") + aim
        carry_z = top + 0.20
        seated_top = in_socket[2] - THREAD.travel_m + GLASS_RADIUS_M
        press_z = seated_top - PALM_ABOVE_GRASP_M - PRESS_OVERSHOOT_M
        hood_grasp = position(state, "hood") + [0.0, 0.0, KNOB_GRASP_M]
        hood_carry_z = top + 0.26
        hood_above = position(state, "hood_above_lamp") + [0.0, 0.0, KNOB_GRASP_M]
        hood_seat = position(state, "hood_seat") + [0.0, 0.0, KNOB_GRASP_M + 0.002]
        return [
            *pick(bulb, bulb[2] + 0.08, tolerance_m=0.005, speed_m=0.012),
            lift(bulb, carry_z, speed_m=0.015, tolerance_m=0.01),
            Waypoint(over(above_socket, carry_z), gripper_open=False, tolerance_m=0.006),
            # In until the thread engages, let go, press down on the glass with the palm: it turns in.
            *press_in(above_socket, in_socket - [0.0, 0.0, 0.003], press_z, hood_carry_z,
                      press_speed_m=PRESS_SPEED_M, press=not self.skip_press),
            *pick(hood_grasp, hood_carry_z, above_tolerance_m=0.01, tolerance_m=0.005, speed_m=0.012),
            lift(hood_grasp, hood_carry_z, tolerance_m=0.01),
            Waypoint(over(hood_above, hood_carry_z), gripper_open=False, tolerance_m=0.008),
            Waypoint(tuple(hood_above), gripper_open=False, tolerance_m=0.005, speed_m=0.01, pause=True),
            Waypoint(tuple(hood_seat), gripper_open=False, tolerance_m=0.005, speed_m=0.006),
            Waypoint(tuple(hood_seat), gripper_open=True),
            Waypoint(over(hood_seat, hood_carry_z), gripper_open=True, tolerance_m=0.01),
        ]
