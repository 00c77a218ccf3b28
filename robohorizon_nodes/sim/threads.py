"""Threaded sockets for the furniture-assembly tasks: a part pressed straight down into an aligned socket
engages its thread and turns as it advances, by the physics of two joints and a gear constraint.

Why press-to-screw: the policy's action space is end-effector delta xyz + gripper (MV-MWM; the scene takes an
optional yaw delta, but neither the gym env nor the experts' (4,) actions carry one), so a part cannot be
turned by the hand. A push-screw (a "Yankee" screwdriver's thread) converts the hand's downward push into
the turn instead, and every part of that is physics:

    socket body    the socket's walls (a bore of ``bore_radius_m``) are ordinary collision shapes, so a part
                   off the axis by more than the clearance lands on the rim and never reaches the thread
    carrier link   a prismatic joint along the socket's -z with limits [0, travel_m]: a thread plate at
                   ``entry_z_m`` that the part's tip lands on; joint friction ``friction_n`` holds it
    spinner link   a revolute joint about z on the carrier; a JOINT_GEAR constraint couples it to the carrier,
                   ``turns`` full turns (clockwise seen from above) over the travel
    engagement     when the part's tip is on the plate, within ``align_tolerance_m`` of the axis and its axis
                   within ``tilt_tolerance_rad`` of the socket's (all measured from the bodies' poses),
                   a JOINT_FIXED constraint ties the part to the spinner at its measured pose: from then on
                   the part only moves along the thread (down = screw in), and stays in once seated

What the task state reads (:class:`Thread`): ``engaged``, ``advance_m`` (carrier joint), ``screw_rad`` (the
spinner joint: the angle the part has turned), ``seated`` (advance within ``SEATED_SLACK_M`` of the travel and
the spinner turned ``seated_fraction`` of the turns). Once seated the carrier is held at the end of travel.
Measured on 2026-12-15 with this module's defaults: the gear is compliant (erp 0.2), so the turn per metre
drifts by up to ~20 % while the part moves fast; the angle read is the spinner's, never the nominal ratio.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Sequence

import numpy as np

from robohorizon_nodes.sim.shapes import Part, box, part_shapes

SEATED_SLACK_M = 0.002


@dataclasses.dataclass(frozen=True)
class ThreadSpec:
    """A socket's thread, in the socket body's frame (metres, radians)."""

    entry_z_m: float                 # height of the thread plate's top before screwing (the tip lands here)
    travel_m: float                  # how far the part advances from entry to seated
    turns: float                     # full turns over the travel
    bore_radius_m: float             # the bore the plate sits in (plate radius = bore - 1.5 mm)
    align_tolerance_m: float = 0.004  # tip within this of the axis to engage
    tilt_tolerance_rad: float = 0.12  # part axis within this of the socket axis to engage
    contact_slack_m: float = 0.002   # tip at most this above the plate counts as on it
    friction_n: float = 1.5          # carrier joint friction (N): holds a released part, yields to a push
    spinner_friction_nm: float = 0.002   # spinner joint friction (N m): ~0.6 N more push at 314 rad/m
    seated_fraction: float = 0.9     # seated = advanced to the end AND turned at least this share of the turns
    lock_force_n: float = 60.0       # once seated, the carrier is held at the end of travel (a tightened thread)

    @property
    def rad_per_m(self) -> float:
        return 2.0 * math.pi * self.turns / self.travel_m


def collar_parts(bore_m: float, wall_m: float, height_m: float, z0_m: float, rgba, staves: int = 8,
                 lead_in_m: float = 0.005) -> list[Part]:
    """A socket's collar as box staves round a bore of radius ``bore_m`` (inner faces on it), bottoms at
    ``z0_m``, with a 45-degree lead-in of ``lead_in_m`` on top (a funnel: a part held a few mm off the axis, or
    tilted a few hundredths of a radian in the grasp, is guided in; measured: seed 14 of the lamp, tilted 0.046
    rad, sat on a plain collar's rim). Links of one body do not collide, so the staves may overlap."""
    parts = []
    half_t = (bore_m + wall_m) * math.tan(math.pi / staves) + 0.0005
    s45 = c45 = math.sqrt(0.5)
    lead_half_t = (bore_m + lead_in_m * s45 + wall_m) * math.tan(math.pi / staves) + 0.0005
    top = z0_m + height_m
    for k in range(staves):
        a = 2 * math.pi * k / staves
        c, s = math.cos(a), math.sin(a)
        r = bore_m + wall_m / 2
        parts.append(box((wall_m / 2, half_t, height_m / 2), pos_m=(r * c, r * s, z0_m + height_m / 2),
                         rgba=rgba, euler_rad=(0.0, 0.0, a)))
        # Lead-in stave: inner face from (bore, top) rising outwards at 45 degrees.
        lr = bore_m + lead_in_m / 2 * s45 + wall_m / 2 * c45
        lz = top + lead_in_m / 2 * c45 - wall_m / 2 * s45
        parts.append(box((wall_m / 2, lead_half_t, lead_in_m / 2), pos_m=(lr * c, lr * s, lz), rgba=rgba,
                         euler_rad=(0.0, math.pi / 4, a)))
    return parts


def create_socket_body(pb, parts: Sequence[Part], spec: ThreadSpec, pos_m, yaw_rad: float = 0.0,
                       mass_kg: float = 0.0, lateral_friction: float = 1.0) -> tuple[int, "Thread"]:
    """A body of ``parts`` (the first is the base, the rest fixed links; see ``shapes.create_body``) with a
    thread (carrier + spinner links) on its local z axis. ``mass_kg`` 0 = static. -> (body id, its Thread)."""
    if not parts or any(parts[0].pos_m) or any(parts[0].euler_rad):
        raise ValueError("the first part is the body frame: give it pos_m = euler_rad = 0")
    volumes = np.array([p.volume_m3() for p in parts])
    masses = mass_kg * volumes / volumes.sum()
    col, vis = part_shapes(pb, parts)
    plate_r, plate_h = spec.bore_radius_m - 0.0015, 0.004
    plate_col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=plate_r, height=plate_h,
                                        collisionFramePosition=[0, 0, -plate_h / 2])
    plate_vis = pb.createVisualShape(pb.GEOM_CYLINDER, radius=plate_r, length=plate_h,
                                     visualFramePosition=[0, 0, -plate_h / 2], rgbaColor=[0.3, 0.3, 0.3, 1])
    n_fixed = len(parts) - 1
    fixed_euler = [pb.getQuaternionFromEuler(p.euler_rad) for p in parts[1:]]
    body = pb.createMultiBody(
        baseMass=float(masses[0]), baseCollisionShapeIndex=col[0], baseVisualShapeIndex=vis[0],
        basePosition=list(pos_m), baseOrientation=pb.getQuaternionFromEuler((0.0, 0.0, yaw_rad)),
        linkMasses=[float(m) for m in masses[1:]] + [0.005, 0.005],
        linkCollisionShapeIndices=col[1:] + [plate_col, -1],
        linkVisualShapeIndices=vis[1:] + [plate_vis, -1],
        linkPositions=[list(p.pos_m) for p in parts[1:]] + [[0.0, 0.0, spec.entry_z_m], [0.0, 0.0, 0.0]],
        linkOrientations=fixed_euler + [[0, 0, 0, 1]] * 2,
        linkInertialFramePositions=[[0.0, 0.0, 0.0]] * (n_fixed + 2),
        linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * (n_fixed + 2),
        linkParentIndices=[0] * n_fixed + [0, n_fixed + 1],
        linkJointTypes=[pb.JOINT_FIXED] * n_fixed + [pb.JOINT_PRISMATIC, pb.JOINT_REVOLUTE],
        linkJointAxis=[[0.0, 0.0, 1.0]] * n_fixed + [[0.0, 0.0, -1.0], [0.0, 0.0, 1.0]],
    )
    for link in range(-1, n_fixed):
        pb.changeDynamics(body, link, lateralFriction=lateral_friction)
    return body, Thread(pb, body, n_fixed, n_fixed + 1, spec)


class Thread:
    """The thread of one socket body: engagement, advance and angle, all read from the physics."""

    def __init__(self, pb, body: int, carrier_link: int, spinner_link: int, spec: ThreadSpec):
        self.pb, self.body, self.spec = pb, body, spec
        self.carrier, self.spinner = carrier_link, spinner_link
        self.part: int | None = None
        self.constraint: int | None = None
        pb.changeDynamics(body, carrier_link, jointLowerLimit=0.0, jointUpperLimit=spec.travel_m,
                          lateralFriction=1.0)
        # The spinner has no collision shape, so PyBullet gives it no inertia; a zero inertia locks the gear.
        pb.changeDynamics(body, spinner_link, localInertiaDiagonal=[2e-6, 2e-6, 2e-6])
        pb.setJointMotorControl2(body, carrier_link, pb.VELOCITY_CONTROL, targetVelocity=0.0,
                                 force=spec.friction_n)
        # A little friction on the spinner too: without it the free spinner crept at a steady speed while the
        # arm moved elsewhere (measured: 0.36 rad and 1.1 mm of advance in 60 steps, nothing touching it).
        pb.setJointMotorControl2(body, spinner_link, pb.VELOCITY_CONTROL, targetVelocity=0.0,
                                 force=spec.spinner_friction_nm)
        self.locked = False
        gear = pb.createConstraint(body, carrier_link, body, spinner_link, pb.JOINT_GEAR, [0, 0, 1],
                                   [0, 0, 0], [0, 0, 0])
        # Bullet's gear holds qdot_carrier + ratio * qdot_spinner = 0 (measured): ratio 1 / rad_per_m turns
        # the spinner by -rad_per_m per metre pushed down, i.e. clockwise seen from above.
        pb.changeConstraint(gear, gearRatio=1.0 / spec.rad_per_m, erp=0.2, maxForce=100)

    # ---- measurements ---------------------------------------------------------------------------------------
    @property
    def engaged(self) -> bool:
        return self.part is not None

    def advance_m(self) -> float:
        return float(self.pb.getJointState(self.body, self.carrier)[0])

    def screw_rad(self) -> float:
        """How far the engaged part has turned (rad, > 0 = screwed in, clockwise seen from above)."""
        return -float(self.pb.getJointState(self.body, self.spinner)[0])

    def seated(self) -> bool:
        """Engaged, pushed to the end of the thread and turned (the spinner's angle, not the nominal ratio)."""
        spec = self.spec
        return (self.engaged and self.advance_m() >= spec.travel_m - SEATED_SLACK_M
                and self.screw_rad() >= spec.seated_fraction * 2.0 * math.pi * spec.turns)

    def update(self, part: int, tip_local_m: Sequence[float]) -> None:
        """Once per control step (``Task.after_physics``): engage ``part`` if it is aligned on the plate; once
        seated, hold the thread at the end of its travel, as a thread tightened against its shoulder holds.
        (Without the hold, the compliant gear let a just-seated part spring back 5 mm when the push ended.)"""
        self.engage_if_aligned(part, tip_local_m)
        if self.engaged and not self.locked and self.seated():
            self.pb.setJointMotorControl2(self.body, self.carrier, self.pb.POSITION_CONTROL,
                                          targetPosition=self.spec.travel_m, force=self.spec.lock_force_n)
            self.locked = True

    def plate_top_world(self) -> np.ndarray:
        return np.asarray(self.pb.getLinkState(self.body, self.carrier, computeForwardKinematics=True)[4])

    def alignment(self, part: int, tip_local_m: Sequence[float]) -> tuple[float, float, float]:
        """(radial offset m of the part's tip from the socket axis, tip height m above the plate,
        tilt rad between the part's z axis and the socket's)."""
        pb = self.pb
        s_pos, s_orn = pb.getBasePositionAndOrientation(self.body)
        p_pos, p_orn = pb.getBasePositionAndOrientation(part)
        tip = pb.multiplyTransforms(p_pos, p_orn, list(tip_local_m), (0, 0, 0, 1))[0]
        inv_pos, inv_orn = pb.invertTransform(s_pos, s_orn)
        local_tip = np.asarray(pb.multiplyTransforms(inv_pos, inv_orn, tip, (0, 0, 0, 1))[0])
        plate_local = np.asarray(pb.multiplyTransforms(inv_pos, inv_orn, self.plate_top_world().tolist(),
                                                       (0, 0, 0, 1))[0])
        s_axis = np.asarray(pb.getMatrixFromQuaternion(s_orn)).reshape(3, 3)[:, 2]
        p_axis = np.asarray(pb.getMatrixFromQuaternion(p_orn)).reshape(3, 3)[:, 2]
        tilt = float(np.arccos(np.clip(float(s_axis @ p_axis), -1.0, 1.0)))
        return float(np.hypot(local_tip[0], local_tip[1])), float(local_tip[2] - plate_local[2]), tilt

    # ---- the one action -------------------------------------------------------------------------------------
    def engage_if_aligned(self, part: int, tip_local_m: Sequence[float]) -> bool:
        """Tie ``part`` to the spinner if its tip (``tip_local_m`` in the part's frame) is on the plate and
        aligned (see the module docstring). Called once per control step; True once engaged."""
        if self.engaged:
            return self.part == part
        radial, above, tilt = self.alignment(part, tip_local_m)
        spec = self.spec
        if radial > spec.align_tolerance_m or above > spec.contact_slack_m or tilt > spec.tilt_tolerance_rad:
            return False
        pb = self.pb
        link = pb.getLinkState(self.body, self.spinner, computeForwardKinematics=True)
        l_pos, l_orn = link[4], link[5]
        p_pos, p_orn = pb.getBasePositionAndOrientation(part)
        inv_pos, inv_orn = pb.invertTransform(l_pos, l_orn)
        rel_pos, rel_orn = pb.multiplyTransforms(inv_pos, inv_orn, p_pos, p_orn)
        self.constraint = pb.createConstraint(self.body, self.spinner, part, -1, pb.JOINT_FIXED, [0, 0, 0],
                                              rel_pos, [0, 0, 0], rel_orn, [0, 0, 0, 1])
        pb.changeConstraint(self.constraint, maxForce=200)
        # The part now rides the plate through the constraint; their contact would only fight it (the plate
        # does not turn: a spigot rubbing on it jammed the cabinet's top at 0.3 rad).
        for link in range(-1, pb.getNumJoints(part)):
            pb.setCollisionFilterPair(self.body, part, self.carrier, link, 0)
        self.part = part
        return True
