"""round_table (FurnitureBench ``round_table``, paper Appendix "FurnitureBench Tasks", horizon 8): assemble a
round tabletop, a round leg and a cross-shaped base into a table.

Analogue (docs/sim.md says where and why it differs from FurnitureBench): built right way up, not upside down,
because the hand cannot flip a part (no wrist roll): the cross-shaped base (a hub with a threaded collar and
two crossed bars along the diagonals) is fixed to the table; the round leg (a free part: a tip below, a
threaded collar on its top, ``sim/threads.py``) stands on the table, easily knocked over as the paper says;
the small round tabletop (7 cm across, graspable across its diameter; a spigot below its centre, a dome on
top for the palm to press) waits in a parts holder, its spigot hanging in an open tube. Both joints are
push-screws: the part is lowered into the aligned collar until its thread engages, released, and pressed
down with the palm; one full turn over 20 mm. The seed sets the places and yaws.

Stages: grasp_leg -> align_leg (over the base's collar) -> insert_leg (engaged) -> screw_leg (seated) ->
grasp_tabletop -> align_tabletop (over the leg's collar) -> insert_tabletop (engaged) -> screw_tabletop.
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from robohorizon_nodes.sim import frames
from robohorizon_nodes.sim.placement import random_side
from robohorizon_nodes.sim.shapes import box, body_pose, create_body, cylinder, open_box_parts, sphere
from robohorizon_nodes.sim.task import (Task, Waypoint, gripper_interface, object_interface, position,
                                        predicate_interface)
from robohorizon_nodes.sim.task_spec import Stage, TaskSpec
from robohorizon_nodes.sim.threads import Thread, ThreadSpec, collar_parts, create_socket_body
from robohorizon_nodes.sim.waypoints import lift, over, pick, press_in

COLLAR_WALL_M, ENTRY_DEPTH_M, TRAVEL_M = 0.004, 0.008, 0.02
# A male tip reaches the plate and goes the whole travel, its shoulder stopping 6 mm above the collar (clear of
# the 3.5 mm lead-in: with 3 mm, the tabletop's spigot bottomed out on the leg's shaft 1.5 mm short).
TIP_LENGTH_M = ENTRY_DEPTH_M + TRAVEL_M + 0.006
# Cross base (static), frame = the hub's centre.
HUB_RADIUS_M, HUB_HALF_Z_M = 0.03, 0.012
BAR_HALF_M = (0.075, 0.012, 0.008)
BASE_BORE_M, BASE_COLLAR_M = 0.0205, 0.03
BASE_THREAD = ThreadSpec(entry_z_m=HUB_HALF_Z_M + BASE_COLLAR_M - ENTRY_DEPTH_M, travel_m=TRAVEL_M, turns=1.0,
                         bore_radius_m=BASE_BORE_M)
# Leg (free), frame = its tip's centre: tip, shaft, threaded collar on top.
LEG_TIP_RADIUS_M, LEG_RADIUS_M, LEG_SHAFT_M = 0.018, 0.022, 0.06
LEG_SHAFT_TOP_M = TIP_LENGTH_M / 2 + LEG_SHAFT_M
LEG_BORE_M, LEG_COLLAR_M = 0.0155, 0.03     # its plate stops 2 mm above the shaft's top
LEG_THREAD = ThreadSpec(entry_z_m=LEG_SHAFT_TOP_M + LEG_COLLAR_M - ENTRY_DEPTH_M, travel_m=TRAVEL_M, turns=1.0,
                        bore_radius_m=LEG_BORE_M)
LEG_TOP_M = LEG_SHAFT_TOP_M + LEG_COLLAR_M + 0.0035          # the lead-in's top edge
LEG_MASS_KG = 0.08
LEG_GRASP_M = LEG_SHAFT_TOP_M - 0.004        # palm (0.037 above the grasp point) clears the collar by 5 mm
LEG_TIP_M = (0.0, 0.0, -TIP_LENGTH_M / 2)
# Tabletop (free), frame = the disk's centre; spigot below, dome on top.
TOP_RADIUS_M, TOP_HALF_Z_M = 0.035, 0.006
SPIGOT_RADIUS_M = 0.0135
DOME_RADIUS_M, DOME_RISE_M = 0.01, 0.005
TOP_MASS_KG = 0.05
TOP_TIP_M = (0.0, 0.0, -TOP_HALF_Z_M - TIP_LENGTH_M)
# Parts holder (static open tube the spigot hangs in).
HOLDER_INNER_HALF_M, HOLDER_WALL_M, HOLDER_HEIGHT_M = 0.02, 0.004, 0.036
# Low friction where the palm presses (the leg's lead-in, the dome): a ring of contacts with friction 1
# would hold the part from turning and jam the thread.
PRESSED_FRICTION = 0.05
ALIGN_RADIUS_M, ALIGN_TILT_RAD, ALIGN_ABOVE_M = 0.006, 0.15, 0.07
ALIGN_TIP_ABOVE_M = 0.04         # the expert holds the tip this far above the collar's top at the align stop
PALM_ABOVE_GRASP_M, PRESS_OVERSHOOT_M = 0.037, 0.005
SCREWED_RAD = 2.0 * math.pi


def _thread_interface(part: str, meaning: str):
    return ((f"{part}.screw_rad", "rad", f"how far the {meaning} has turned in its thread (6.28 = screwed in)"),
            (f"{part}.advance_m", "m", f"how far the {meaning} has advanced down the thread (0.02 = screwed in)"),
            (f"{part}.tilt_rad", "rad", f"angle between the {meaning}'s axis and world up"))


class RoundTable(Task):
    spec = TaskSpec(
        name="round_table",
        horizon=8,
        descriptions=("assemble the round table", "screw the leg into the cross base, then the tabletop onto the leg",
                      "build the round table from its base, leg and tabletop",
                      "put the round leg on the base and the round top on the leg",
                      "assemble one rounded tabletop, rounded leg and cross-shaped table base"),
        objects=("base", "leg", "tabletop"),
        conditions=(
            "The leg is grasped at the top of its shaft; the tabletop across its diameter.",
            "A part is considered grasped when both fingers touch it while the gripper is closed.",
            "A part is aligned when it is held upright within 6 mm of its socket's axis, its tip at most 7 cm "
            "above the thread plate.",
            "A part's thread is engaged when its tip is on the thread plate within 4 mm of the axis; it is "
            "screwed in when pressed down the full 20 mm (screw_rad about 6.28, one turn).",
        ),
        success_text="The leg is screwed into the base and the tabletop onto the leg: three parts assembled.",
        stages=(
            Stage("grasp_leg", "grasp the round leg", done_when=("grasped.leg",), reach=("gripper", "leg")),
            Stage("align_leg", "hold the leg upright over the base's collar", done_when=("aligned.leg",),
                  reach=("leg", "leg_above_base")),
            Stage("insert_leg", "lower the leg into the collar until its thread engages", done_when=("engaged.leg",),
                  reach=("leg", "leg_in_base")),
            Stage("screw_leg", "press the leg down to screw it in", done_when=("screwed.leg",),
                  reach=("gripper", "leg"), joint_target=("leg.screw_rad", SCREWED_RAD)),
            Stage("grasp_tabletop", "grasp the round tabletop", done_when=("grasped.tabletop",),
                  reach=("gripper", "tabletop")),
            Stage("align_tabletop", "hold the tabletop over the leg's collar", done_when=("aligned.tabletop",),
                  reach=("tabletop", "tabletop_above_leg")),
            Stage("insert_tabletop", "lower the tabletop onto the leg until its thread engages",
                  done_when=("engaged.tabletop",), reach=("tabletop", "tabletop_on_leg")),
            Stage("screw_tabletop", "press the tabletop down to screw it on", done_when=("screwed.tabletop",),
                  reach=("gripper", "tabletop"), joint_target=("tabletop.screw_rad", SCREWED_RAD)),
        ),
        max_steps=500,
        state_interface=gripper_interface()
        + object_interface("base", "centre of the cross base's hub (fixed to the table)")
        + object_interface("leg", "the leg's grasp point, near the top of its shaft")
        + object_interface("tabletop", "centre of the round tabletop")
        + object_interface("leg_above_base", "where the leg's grasp point is when it is aligned over the base")
        + object_interface("leg_in_base", "where the leg's grasp point is when its thread engages")
        + object_interface("tabletop_above_leg", "where the tabletop's centre is when aligned over the leg")
        + object_interface("tabletop_on_leg", "where the tabletop's centre is when its thread engages")
        + _thread_interface("leg", "leg") + _thread_interface("tabletop", "tabletop")
        + predicate_interface(("grasped.leg", "the leg is held by both fingers"),
                              ("aligned.leg", "the leg is held upright over the base's collar"),
                              ("engaged.leg", "the leg's thread has engaged the base's"),
                              ("screwed.leg", "the leg is screwed all the way into the base"),
                              ("grasped.tabletop", "the tabletop is held by both fingers"),
                              ("aligned.tabletop", "the tabletop is held over the leg's collar"),
                              ("engaged.tabletop", "the tabletop's thread has engaged the leg's"),
                              ("screwed.tabletop", "the tabletop is screwed all the way onto the leg")),
    )
    success_when = ("screwed.leg", "screwed.tabletop")
    # Deliberate expert faults, for the tests: aim the leg off the base's axis; leave the parts unpressed.
    insert_offset_m: tuple[float, float] = (0.0, 0.0)
    skip_press: bool = False

    def build(self, scene, rng: np.random.Generator) -> None:
        pb, top = scene.pb, scene.cfg.table_top_z_m
        side = random_side(rng)
        base_xy = (rng.uniform(-0.02, 0.06), rng.uniform(-0.04, 0.04))
        leg_xy = (rng.uniform(-0.10, 0.05), side * rng.uniform(0.17, 0.23))
        holder_xy = (rng.uniform(-0.05, 0.10), -side * rng.uniform(0.17, 0.23))
        yaws = rng.uniform(-np.pi, np.pi, size=3)
        wood, dark, metal = (0.62, 0.45, 0.30, 1.0), (0.45, 0.31, 0.20, 1.0), (0.55, 0.55, 0.6, 1.0)
        base_parts = [cylinder(HUB_RADIUS_M, 2 * HUB_HALF_Z_M, rgba=dark)]
        base_parts += [box(BAR_HALF_M, pos_m=(0, 0, BAR_HALF_M[2] - HUB_HALF_Z_M), rgba=dark,
                           euler_rad=(0, 0, a)) for a in (math.pi / 4, -math.pi / 4)]
        base_parts += collar_parts(BASE_BORE_M, COLLAR_WALL_M, BASE_COLLAR_M, HUB_HALF_Z_M, metal)
        self.bodies["base"], self.base_thread = create_socket_body(
            pb, base_parts, BASE_THREAD, (*base_xy, top + HUB_HALF_Z_M), yaw_rad=float(yaws[0]))
        leg_parts = [cylinder(LEG_TIP_RADIUS_M, TIP_LENGTH_M, rgba=metal),
                     cylinder(LEG_RADIUS_M, LEG_SHAFT_M, pos_m=(0, 0, TIP_LENGTH_M / 2 + LEG_SHAFT_M / 2), rgba=wood)]
        leg_collar = collar_parts(LEG_BORE_M, COLLAR_WALL_M, LEG_COLLAR_M, LEG_SHAFT_TOP_M, metal)
        leg_parts += leg_collar
        self.bodies["leg"], self.leg_thread = create_socket_body(
            pb, leg_parts, LEG_THREAD, (*leg_xy, top + TIP_LENGTH_M / 2 + 0.001), yaw_rad=float(yaws[1]),
            mass_kg=LEG_MASS_KG, lateral_friction=scene.cfg.object_lateral_friction)
        for link in range(len(leg_parts) - len(leg_collar) - 1, len(leg_parts) - 1):   # the collar's staves
            pb.changeDynamics(self.bodies["leg"], link, lateralFriction=PRESSED_FRICTION)
        holder_z = top + 0.003
        self.bodies["holder"] = create_body(pb, open_box_parts(
            HOLDER_INNER_HALF_M, HOLDER_WALL_M, (HOLDER_HEIGHT_M - 0.003) / 2, 0.003 + (HOLDER_HEIGHT_M - 0.003) / 2,
            0.003, metal, metal), 0.0, (*holder_xy, holder_z))
        rim_z = holder_z + HOLDER_HEIGHT_M
        self.bodies["tabletop"] = create_body(pb, [
            cylinder(TOP_RADIUS_M, 2 * TOP_HALF_Z_M, rgba=wood),
            cylinder(SPIGOT_RADIUS_M, TIP_LENGTH_M, pos_m=(0, 0, -TOP_HALF_Z_M - TIP_LENGTH_M / 2), rgba=metal),
            sphere(DOME_RADIUS_M, pos_m=(0, 0, TOP_HALF_Z_M + DOME_RISE_M - DOME_RADIUS_M), rgba=dark),
        ], TOP_MASS_KG, (*holder_xy, rim_z + TOP_HALF_Z_M + 0.001), yaw_rad=float(yaws[2]),
            lateral_friction=scene.cfg.object_lateral_friction)
        pb.changeDynamics(self.bodies["tabletop"], 1, lateralFriction=PRESSED_FRICTION)   # the dome

    def after_physics(self, scene) -> None:
        self.base_thread.update(self.bodies["leg"], LEG_TIP_M)
        self.leg_thread.update(self.bodies["tabletop"], TOP_TIP_M)

    # ---- state ------------------------------------------------------------------------------------------------
    @staticmethod
    def _socket_sites(thread: Thread, tip_below_entity_m: float, axis_xy, yaw: float, collar_top_z: float):
        """(entity position when aligned over ``thread``'s collar, entity position when engaged)."""
        plate_z = float(thread.plate_top_world()[2])
        return ((np.array([*axis_xy, collar_top_z + ALIGN_TIP_ABOVE_M + tip_below_entity_m]), yaw),
                (np.array([*axis_xy, plate_z + tip_below_entity_m]), yaw))

    def entity_poses(self, scene):
        pb = scene.pb
        base_pos, base_yaw = body_pose(pb, self.bodies["base"])
        leg_pos, leg_rot = frames.base_position_and_rotation(pb, self.bodies["leg"])
        _, leg_yaw = body_pose(pb, self.bodies["leg"])
        top_pos, top_yaw = body_pose(pb, self.bodies["tabletop"])
        leg_tip_below = LEG_GRASP_M - LEG_TIP_M[2]
        top_tip_below = -TOP_TIP_M[2]
        leg_above, leg_in = self._socket_sites(self.base_thread, leg_tip_below, base_pos[:2], base_yaw,
                                               base_pos[2] + HUB_HALF_Z_M + BASE_COLLAR_M)
        leg_collar_top = leg_pos + leg_rot[:, 2] * (LEG_SHAFT_TOP_M + LEG_COLLAR_M)
        top_above, top_in = self._socket_sites(self.leg_thread, top_tip_below, leg_collar_top[:2], leg_yaw,
                                               leg_collar_top[2])
        return {"base": (base_pos, base_yaw), "leg": (leg_pos + leg_rot[:, 2] * LEG_GRASP_M, leg_yaw),
                "tabletop": (top_pos, top_yaw), "leg_above_base": leg_above, "leg_in_base": leg_in,
                "tabletop_above_leg": top_above, "tabletop_on_leg": top_in}

    def joint_values(self, scene) -> dict[str, float]:
        out = {}
        for part, thread in (("leg", self.base_thread), ("tabletop", self.leg_thread)):
            out.update({f"{part}.screw_rad": thread.screw_rad(), f"{part}.advance_m": thread.advance_m(),
                        f"{part}.tilt_rad": frames.tilt_rad(scene.pb, self.bodies[part])})
        return out

    def predicates(self, scene, state: Mapping[str, float]) -> dict[str, float]:
        out = {}
        for part, thread, tip in (("leg", self.base_thread, LEG_TIP_M), ("tabletop", self.leg_thread, TOP_TIP_M)):
            grasped = self.grasped(scene, part)
            radial, above, _ = thread.alignment(self.bodies[part], tip)
            aligned = (grasped and radial < ALIGN_RADIUS_M and state[f"{part}.tilt_rad"] < ALIGN_TILT_RAD
                       and above < ALIGN_ABOVE_M)
            out.update({f"grasped.{part}": float(grasped), f"aligned.{part}": float(aligned),
                        f"engaged.{part}": float(thread.engaged), f"screwed.{part}": float(thread.seated())})
        return out

    # ---- expert -----------------------------------------------------------------------------------------------
    def expert_waypoints(self, scene) -> list[Waypoint]:
        state = self.task_state(scene)
        top = scene.cfg.table_top_z_m
        carry_z = top + 0.24
        aim = np.array([*self.insert_offset_m, 0.0])
        leg = position(state, "leg")
        leg_above = position(state, "leg_above_base") + aim
        leg_in = position(state, "leg_in_base") + aim - [0.0, 0.0, 0.003]
        seated_leg_top = leg_in[2] + 0.003 - TRAVEL_M - LEG_GRASP_M + LEG_TOP_M
        leg_press_z = seated_leg_top - PALM_ABOVE_GRASP_M - PRESS_OVERSHOOT_M
        # Where the tabletop's sites will be once the leg is in: the leg's collar moves down by the travel.
        tabletop = position(state, "tabletop")
        shift = position(state, "leg_in_base") - leg + [0.0, 0.0, -TRAVEL_M]
        top_above = position(state, "tabletop_above_leg") + shift
        top_in = position(state, "tabletop_on_leg") + shift - [0.0, 0.0, 0.003]
        dome_seated = top_in[2] + 0.003 - TRAVEL_M + TOP_HALF_Z_M + DOME_RISE_M
        top_press_z = dome_seated - PALM_ABOVE_GRASP_M - PRESS_OVERSHOOT_M
        press = not self.skip_press
        return [
            *pick(leg, leg[2] + 0.08, tolerance_m=0.005, speed_m=0.012),
            lift(leg, carry_z, speed_m=0.015, tolerance_m=0.01),
            Waypoint(over(leg_above, carry_z), gripper_open=False, tolerance_m=0.006),
            *press_in(leg_above, leg_in, leg_press_z, carry_z, press=press),
            *pick(tabletop, carry_z, above_tolerance_m=0.01, tolerance_m=0.005, speed_m=0.012),
            lift(tabletop, carry_z, tolerance_m=0.01),
            Waypoint(over(top_above, carry_z), gripper_open=False, tolerance_m=0.006),
            *press_in(top_above, top_in, top_press_z, carry_z, press=press),
        ]
